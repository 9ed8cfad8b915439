# Open Job Description (the job format of AWS Deadline Cloud): a command-line scene's frames,
# in chunks of ChunkSize frames a task. Check: openjd check farm/openjd/scene-frames.yaml
# Run here:  openjd run farm/openjd/scene-frames.yaml --step Render -p ProjectDir=$PWD \
#              -p SceneFile=$PWD/examples/melting.json -p OutputFile=/tmp/melt/frame.png -p FrameEnd=4
specificationVersion: 'jobtemplate-2023-09'
name: Hypertexture frames of {{RawParam.SceneFile}}
parameterDefinitions:
- name: ProjectDir
  type: PATH
  objectType: DIRECTORY
  dataFlow: IN
  description: The Hypertexture project (the folder holding core/), as the farm's workers see it
- name: SceneFile
  type: PATH
  objectType: FILE
  dataFlow: IN
  description: The scene description (JSON)
- name: OutputFile
  type: PATH
  objectType: FILE
  dataFlow: OUT
  description: The frames' file name; frames are numbered into it (frame.png -> frame_0001.png, ...)
- name: FrameStart
  type: INT
  default: 1
  minValue: 0
- name: FrameEnd
  type: INT
  default: 24
  minValue: 0
- name: ChunkSize
  type: INT
  default: 4
  minValue: 1
  description: Frames a task renders (one field build serves them all)
- name: Python
  type: STRING
  default: python3
  description: The Python (3.11 or later, with NumPy) on the workers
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
        command: "{{Param.Python}}"
        args:
        - "-c"
        - "import sys; sys.path.insert(0, sys.argv[1]); from core.__main__ import main; sys.exit(main(sys.argv[2:]))"
        - "{{Param.ProjectDir}}"
        - render
        - "{{Param.SceneFile}}"
        - --frames
        - "{{Task.Param.ChunkStart}}"
        - "{{Param.FrameEnd}}"
        - --chunk
        - "{{Param.ChunkSize}}"
        - --out
        - "{{Param.OutputFile}}"
