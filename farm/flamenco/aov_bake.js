// SPDX-License-Identifier: GPL-3.0-or-later
// AOV bakes as a Flamenco job type: put this file in the Flamenco Manager's scripts/ folder. One
// task per chunk of frames of each scene, running Flamenco's `blender-render` command with
// `-c aov bake` arguments (the AOV extension installed in the Workers' Blender); a last task
// collects the tasks' reports into OUT_DIR/manifest.json and fails if a frame is missing.
// The same parameters and contract as farm/openjd/aov_bake (README › Farm).

const JOB_TYPE = {
    label: "AOV Bake",
    description: "Bake ambient occlusion with Ambient Occlusion Volumes, chunks of frames in parallel",
    settings: [
        // the .blend files: the submitted one, or several separated by ';'
        { key: "scenes", type: "string", subtype: "file_path", required: true,
          eval: "bpy.data.filepath", description: "The .blend files to bake, separated by ';'" },
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          description: "Frames, as bake --frames takes them: 1-24, 1-3,5,7-20:2" },
        { key: "chunk_size", type: "int32", default: 1, propargs: { min: 1 }, description: "Frames per task" },
        { key: "target", type: "string", default: "camera", choices: ["camera", "vertex", "texture"] },
        { key: "objects", type: "string", default: "", description: "vertex and texture: NAME[,NAME…]" },
        { key: "texture_size", type: "int32", default: 1024, propargs: { min: 1 } },
        { key: "width", type: "int32", default: 0, description: "camera: pixels; 0: the scene's resolution" },
        { key: "height", type: "int32", default: 0 },
        { key: "delta", type: "string", default: "", description: "δ in scene units; empty: the scene's own" },
        { key: "falloff", type: "string", default: "linear", choices: ["linear", "step"] },
        { key: "out_dir", type: "string", subtype: "dir_path", required: true,
          description: "Where the images, reports/ and manifest.json go" },
        { key: "out_pattern", type: "string", default: "{name}_####.exr",
          description: "{name} = the .blend's name, #### = the frame (vertex: a .blend)" },
    ],
};

function sceneList(settings) {
    return settings.scenes.split(";").map((s) => s.trim()).filter((s) => s.length > 0);
}

function baseName(path) {
    const name = path.replace(/\\/g, "/").split("/").pop();
    return name.toLowerCase().endsWith(".blend") ? name.slice(0, -6) : name;
}

function joinPath(folder, name) {
    return folder.replace(/[\\/]+$/, "") + "/" + name;
}

// the `-c aov bake` arguments of one chunk of one scene (the scene is Blender's blendfile)
function bakeArgs(settings, scene, chunk) {
    const out = joinPath(settings.out_dir, settings.out_pattern);
    const args = ["-c", "aov", "bake", "--frames", chunk, "--target", settings.target,
                  "--falloff", settings.falloff, "--quiet",
                  "--report", joinPath(settings.out_dir, `reports/${baseName(scene)}_${chunk}.json`)];
    if (settings.delta) args.push("--delta", String(settings.delta));
    if (settings.target === "vertex") {
        args.push("--objects", settings.objects, "--save", out);
    } else if (settings.target === "texture") {
        args.push("--objects", settings.objects, "--size", String(settings.texture_size), "--out", out);
    } else {
        args.push("--out", out);
        if (settings.width > 0) args.push("--width", String(settings.width), "--height", String(settings.height));
    }
    return args;
}

function compileJob(job) {
    const settings = job.settings;
    const scenes = sceneList(settings);
    if (scenes.length === 0) throw "AOV Bake: no .blend file in 'scenes'";
    const bakes = [];
    for (const scene of scenes) {
        for (const chunk of frameChunker(settings.frames, settings.chunk_size)) {
            const task = author.Task(`aov-${baseName(scene)}-${chunk}`, "blender");
            task.addCommand(author.Command("blender-render", {
                exe: "{blender}",
                exeArgs: "{blenderArgs}",
                argsBefore: [],
                blendfile: scene,
                args: bakeArgs(settings, scene, chunk),
            }));
            job.addTask(task);
            bakes.push(task);
        }
    }
    const collect = author.Task("aov-collect", "misc");
    collect.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: scenes[0],
        args: ["-c", "aov", "collect", settings.out_dir, "--frames", settings.frames, "--scenes", ...scenes],
    }));
    for (const task of bakes) collect.addDependency(task);
    job.addTask(collect);
}
