# AOV bakes as an Open Job Description job (AWS Deadline Cloud's job format; `openjd run` runs it
# locally). One task = one scene × one contiguous chunk of frames; the last step collects the
# tasks' reports into OutDir/manifest.json and fails if a frame is missing. README › Farm.
specificationVersion: jobtemplate-2023-09
extensions: [TASK_CHUNKING, EXPR]
name: "AOV bake"
description: Bake ambient occlusion with Ambient Occlusion Volumes (aov_addon), frame chunks in parallel.
parameterDefinitions:
- name: Scenes
  type: LIST[PATH]
  description: The .blend files to bake (never written).
- name: Frames
  type: STRING
  default: "1"
  description: "Frames, as bake --frames takes them: 1-24, 1-3,5,7-20:2."
- name: ChunkSize
  type: INT
  default: 1
  minValue: 1
  description: Frames per task.
- name: Target
  type: STRING
  allowedValues: [camera, vertex, texture]
  default: camera
- name: Objects
  type: STRING
  default: ""
  description: "vertex and texture: the receiving meshes, NAME[,NAME…]."
- name: TextureSize
  type: INT
  default: 1024
  minValue: 1
  description: "texture: width and height in texels."
- name: Width
  type: INT
  default: 0
  minValue: 0
  description: "camera: pixels across; 0 for the scene's render resolution (then Height 0 too)."
- name: Height
  type: INT
  default: 0
  minValue: 0
- name: Delta
  type: STRING
  default: ""
  description: Occlusion distance δ in scene units; empty for each scene's own AOV distance.
- name: Falloff
  type: STRING
  allowedValues: [linear, step]
  default: linear
- name: OutDir
  type: PATH
  objectType: DIRECTORY
  dataFlow: OUT
  description: Where the images (or, for vertex, the baked .blend files), reports/ and manifest.json go.
- name: OutPattern
  type: STRING
  default: "{name}_####.exr"
  description: "Output file name in OutDir: {name} = the .blend's name, #### = the frame (vertex: a .blend)."
- name: BakeCommand
  type: STRING
  allowedValues: [blender, python]
  default: blender
  description: "blender: `Blender -b SCENE -c aov bake` (the extension installed); python: `Python -m aov_addon bake` (the pip bpy)."
- name: Blender
  type: STRING
  default: blender
  description: The Blender executable (BakeCommand blender).
- name: Python
  type: STRING
  default: python3
  description: The Python with bpy and aov_addon importable (BakeCommand python).
- name: AddonPath
  type: STRING
  default: ""
  description: "A folder put on PYTHONPATH (BakeCommand python): the one that holds aov_addon."
steps:
- name: Bake
  parameterSpace:
    taskParameterDefinitions:
    - name: Scene
      type: PATH
      range: "{{RawParam.Scenes}}"
    - name: Frame
      type: CHUNK[INT]
      range: "{{Param.Frames}}"
      chunks:
        defaultTaskCount: "{{Param.ChunkSize}}"
        rangeConstraint: CONTIGUOUS
  script:
    actions:
      onRun:
        command: bash
        args: ["{{Task.File.Bake}}", "{{Task.Param.Scene}}", "{{Task.Param.Frame}}", "{{Param.Target}}",
               "{{Param.Objects}}", "{{Param.TextureSize}}", "{{Param.Delta}}", "{{Param.Falloff}}",
               "{{Param.OutDir}}", "{{Param.OutPattern}}", "{{Param.BakeCommand}}", "{{Param.Blender}}",
               "{{Param.Python}}", "{{Param.AddonPath}}", "{{Param.Width}}", "{{Param.Height}}"]
    embeddedFiles:
    - name: Bake
      type: TEXT
      data: |
        set -euo pipefail
        scene=$1 frames=$2 target=$3 objects=$4 size=$5 delta=$6 falloff=$7 outdir=$8 pattern=$9
        command=${10} blender=${11} python=${12} addon_path=${13} width=${14} height=${15}
        name=$(basename "$scene" .blend)
        mkdir -p "$outdir/reports"
        # the report names the task (scene and chunk): a retried task rewrites only its own
        args=(--frames "$frames" --target "$target" --falloff "$falloff" --quiet
              --report "$outdir/reports/${name}_${frames}.json")
        if [ -n "$delta" ]; then args+=(--delta "$delta"); fi
        case $target in
            vertex) args+=(--objects "$objects" --save "$outdir/$pattern") ;;
            texture) args+=(--objects "$objects" --size "$size" --out "$outdir/$pattern") ;;
            *) args+=(--out "$outdir/$pattern")
               if [ "$width" != 0 ]; then args+=(--width "$width" --height "$height"); fi ;;
        esac
        if [ "$command" = blender ]; then
            exec "$blender" -b "$scene" -c aov bake "${args[@]}"
        fi
        export PYTHONPATH="$addon_path${PYTHONPATH:+:$PYTHONPATH}"
        exec "$python" -m aov_addon bake "$scene" "${args[@]}"
- name: Collect
  dependencies:
  - dependsOn: Bake
  script:
    actions:
      onRun:
        command: bash
        args: ["{{Task.File.Collect}}", "{{Param.OutDir}}", "{{Param.Frames}}", "{{Param.BakeCommand}}",
               "{{Param.Blender}}", "{{Param.Python}}", "{{Param.AddonPath}}"]
    embeddedFiles:
    - name: Collect
      type: TEXT
      data: |
        set -euo pipefail
        outdir=$1 frames=$2 command=$3 blender=$4 python=$5 addon_path=$6
        scenes=({{repr_sh(Param.Scenes)}})
        if [ "$command" = blender ]; then
            exec "$blender" -b -c aov collect "$outdir" --frames "$frames" --scenes "${scenes[@]}"
        fi
        export PYTHONPATH="$addon_path${PYTHONPATH:+:$PYTHONPATH}"
        exec "$python" -m aov_addon collect "$outdir" --frames "$frames" --scenes "${scenes[@]}"
