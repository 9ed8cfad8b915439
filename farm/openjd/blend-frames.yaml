# Open Job Description (the job format of AWS Deadline Cloud): a saved .blend's hypertexture
# animation (numbered images at the scene's output path, or a VDB sequence per object beside
# its VDB File), in chunks of ChunkSize frames a task, each `blender --background FILE
# --python-expr ...`. The workers' Blender needs the Hypertexture extension enabled. Paths the
# .blend holds should be relative (//), so they resolve beside it on every worker.
# Check: openjd check farm/openjd/blend-frames.yaml
specificationVersion: 'jobtemplate-2023-09'
name: Hypertexture animation of {{RawParam.BlendFile}}
parameterDefinitions:
- name: BlendFile
  type: PATH
  objectType: FILE
  dataFlow: IN
  description: The saved .blend (its hypertextured objects and settings render, not a selection)
- name: FrameStart
  type: INT
  default: 1
  minValue: 0
- name: FrameEnd
  type: INT
  default: 250
  minValue: 0
- name: ChunkSize
  type: INT
  default: 10
  minValue: 1
  description: Frames a task renders (one Blender start and one field build serve them all)
- name: Output
  type: STRING
  default: IMAGES
  allowedValues: [IMAGES, VOLUMES]
  description: "IMAGES: numbered images at the scene's output path; VOLUMES: a VDB sequence per object"
- name: Blender
  type: STRING
  default: blender
  description: The Blender executable on the workers (4.2 or later)
steps:
- name: Render
  parameterSpace:
    taskParameterDefinitions:
    - name: ChunkStart
      type: INT
      range: "{{Param.FrameStart}}-{{Param.FrameEnd}}:{{Param.ChunkSize}}"
  script:
    actions:
      onRun:
        command: "{{Param.Blender}}"
        args:
        - --background
        - "{{Param.BlendFile}}"
        - --python-exit-code
        - "1"
        - --python-expr
        - >-
          import bpy, importlib, sys;
          ext = [k for k in bpy.context.preferences.addons.keys() if k.split('.')[-1] == 'hypertexture'];
          ext or sys.exit(print('error: the Hypertexture extension is not enabled in this Blender', file=sys.stderr) or 1);
          importlib.import_module(ext[0] + '.hypertexture_addon.farm').render_chunk(r'{{Param.BlendFile}}',
          {{Task.Param.ChunkStart}}, min({{Task.Param.ChunkStart}} + {{Param.ChunkSize}} - 1, {{Param.FrameEnd}}),
          '{{Param.Output}}')
