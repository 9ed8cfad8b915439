// Flamenco v3 job type: a saved .blend's hypertexture animation in chunks of frames, each a
// `blender --background FILE --python-expr ...` task calling the add-on's
// hypertexture_addon.farm.render_chunk (numbered images, or a VDB sequence per object).
// Put this file in the Flamenco Manager's scripts/ folder; the workers' Blender needs the
// Hypertexture extension enabled. Paths the .blend holds should be relative (//).

const JOB_TYPE = {
  label: "Hypertexture Animation",
  description: "Render the hypertextured objects of a .blend, frame chunk by frame chunk",
  settings: [
    { key: "frames", type: "string", required: true,
      eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
      evalInfo: { showLinkButton: true, description: "The scene's frame range" },
      description: "Frames to render, as '1-250' or '1-10,20-30'" },
    { key: "chunk_size", type: "int32", default: 10, visible: "submission",
      description: "Frames a task renders (one Blender start and one field build serve them all)" },
    { key: "output", type: "string", choices: ["IMAGES", "VOLUMES"], default: "IMAGES", visible: "submission",
      description: "IMAGES: numbered images at the scene's output path; VOLUMES: a VDB sequence per object" },
    { key: "blendfile", type: "string", required: true, visible: "web",
      description: "The .blend file to render" },
  ],
};

function compileJob(job) {
  const settings = job.settings;
  for (const chunk of frameChunker(settings.frames, settings.chunk_size)) {
    const task = author.Task(`hypertexture-${chunk}`, "blender");
    for (const [start, end] of contiguous(chunk)) {
      task.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: settings.blendfile,
        args: ["--python-exit-code", "1", "--python-expr", expression(settings.blendfile, start, end, settings.output)],
      }));
    }
    job.addTask(task);
  }
}

// "1-4,7,9-10" -> [[1, 4], [7, 7], [9, 10]]: render_chunk renders one unbroken range at a time.
function contiguous(chunk) {
  return String(chunk).split(",").map((part) => {
    const [a, b] = part.split("-").map((x) => parseInt(x, 10));
    return [a, Number.isNaN(b) || b === undefined ? a : b];
  });
}

function expression(blendfile, start, end, output) {
  const quoted = JSON.stringify(blendfile); // a Python string literal too
  return [
    "import bpy, importlib, sys",
    "ext = [k for k in bpy.context.preferences.addons.keys() if k.split('.')[-1] == 'hypertexture']",
    "ext or sys.exit(print('error: the Hypertexture extension is not enabled in this Blender', file=sys.stderr) or 1)",
    `importlib.import_module(ext[0] + '.hypertexture_addon.farm').render_chunk(${quoted}, ${start}, ${end}, '${output}')`,
  ].join("; ");
}
