// A stand-in for the globals a Flamenco Manager gives a job compiler script (author, frameChunker,
// print), to run farm/flamenco/aov_bake.js under Node:
//   node tests/flamenco_stub.js farm/flamenco/aov_bake.js '{"scenes": …, "frames": "1-5", …}'
// prints the compiled job as JSON: its tasks, each with its commands, dependencies and the command
// line each blender-render command runs (Flamenco's: exe exeArgs argsBefore blendfile args, with
// the Manager's default variables {blender} = blender and {blenderArgs} = -b -y).
"use strict";
const fs = require("fs");
const vm = require("vm");

// Flamenco's frame chunker: the frames in order, chunkSize at a time, each chunk written back as
// a frame list (runs of three or more as A-B, others separated by commas: "1,2", "5", "3-8,13")
function parseFrames(text) {
    const frames = [];
    for (const item of String(text).split(",")) {
        const m = item.trim().match(/^(-?\d+)(?:-(-?\d+))?$/);
        if (!m) throw `frameChunker: cannot parse ${JSON.stringify(text)}`;
        const a = Number(m[1]), b = m[2] === undefined ? a : Number(m[2]);
        for (let f = a; f <= b; f++) frames.push(f);
    }
    return frames;
}

function compress(frames) {
    const parts = [];
    let start = 0;
    for (let i = 1; i <= frames.length; i++) {
        if (i < frames.length && frames[i] === frames[i - 1] + 1) continue;
        const run = frames.slice(start, i);
        parts.push(run.length >= 3 ? `${run[0]}-${run[run.length - 1]}` : run.join(","));
        start = i;
    }
    return parts.join(",");
}

function frameChunker(text, chunkSize) {
    const frames = parseFrames(text), chunks = [];
    for (let i = 0; i < frames.length; i += chunkSize) chunks.push(compress(frames.slice(i, i + chunkSize)));
    return chunks;
}

const VARIABLES = { "{blender}": "blender", "{blenderArgs}": "-b -y" };
const expand = (text) => VARIABLES[text] !== undefined ? VARIABLES[text] : text;

const author = {
    Task(name, type) {
        return { name, type, commands: [], dependencies: [],
                 addCommand(command) { this.commands.push(command); },
                 addDependency(task) { this.dependencies.push(task.name); } };
    },
    Command(type, parameters) { return { type, parameters }; },
};

function commandLine(command) {
    const p = command.parameters;
    if (command.type !== "blender-render") throw `unexpected command ${command.type}`;
    return [expand(p.exe), ...expand(p.exeArgs).split(/\s+/).filter(Boolean), ...p.argsBefore,
            ...(p.blendfile ? [p.blendfile] : []), ...p.args];
}

const [script, settingsJson] = process.argv.slice(2);
const job = { settings: JSON.parse(settingsJson), tasks: [], addTask(task) { this.tasks.push(task); } };
const context = vm.createContext({ author, frameChunker, print: () => {}, job });
vm.runInContext(fs.readFileSync(script, "utf8") + "\ncompileJob(job);", context, { filename: script });
console.log(JSON.stringify({
    label: vm.runInContext("JOB_TYPE.label", context),
    settings: vm.runInContext("JOB_TYPE.settings.map((s) => s.key)", context),
    tasks: job.tasks.map((t) => ({ name: t.name, type: t.type, dependencies: t.dependencies,
                                   commands: t.commands.map(commandLine) })),
}));
