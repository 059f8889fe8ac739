#!/usr/bin/env python3
"""Compares two run folders of `cargo xtask train` for a behaviour-preserving
change: results.json without run.timings_s, train.jsonl without steps_per_s,
and every file of episodes/, dagger/, model*/, features/ and checkpoints/:
byte for byte, or, for safetensors files, tensor for tensor (burn writes the
header's metadata map in hash-map order, and feature files carry the encoder
file's hash, so two runs of the same binary differ there). burnpack (.bpk)
checkpoint files are compared byte for byte only (their metadata is a map too:
two runs of the same binary differ). Exit status 1 when the runs differ in
anything but those.

Usage: compare_runs.py RUN_A RUN_B
"""
import json
import os
import struct
import sys


def results(path):
    r = json.load(open(path))
    r["run"].pop("timings_s", None)
    return r


def log(path):
    out = []
    for line in open(path):
        j = json.loads(line)
        j.pop("steps_per_s", None)
        out.append(j)
    return out


def tensors(path):
    b = open(path, "rb").read()
    n = struct.unpack("<Q", b[:8])[0]
    header = json.loads(b[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    meta.pop("encoder", None)
    return header, meta, b[8 + n :]


def files(d):
    out = {}
    for root, _, names in os.walk(d):
        for f in names:
            p = os.path.join(root, f)
            out[os.path.relpath(p, d)] = p
    return out


def main(a, b):
    same = True
    eq = results(f"{a}/results.json") == results(f"{b}/results.json")
    print("results.json equal (run.timings_s removed):", eq)
    same &= eq
    eq = log(f"{a}/train.jsonl") == log(f"{b}/train.jsonl")
    print("train.jsonl equal (steps_per_s removed):", eq)
    same &= eq
    enc = f"{a}/encoder.safetensors"
    if os.path.exists(enc):
        eq = tensors(enc) == tensors(f"{b}/encoder.safetensors")
        print("encoder.safetensors tensors equal:", eq)
        same &= eq
    for d in sorted(x for x in os.listdir(a) if os.path.isdir(os.path.join(a, x))):
        fa, fb = files(f"{a}/{d}"), files(f"{b}/{d}")
        if set(fa) != set(fb):
            print(f"{d}/: different files: {sorted(set(fa) ^ set(fb))}")
            same = False
            continue
        byte, tens, bpk, other = 0, 0, [], []
        for k in sorted(fa):
            x, y = open(fa[k], "rb").read(), open(fb[k], "rb").read()
            if x == y:
                byte += 1
            elif k.endswith(".safetensors") and tensors(fa[k]) == tensors(fb[k]):
                tens += 1
            elif k.endswith(".bpk"):
                bpk.append(k)
            else:
                other.append(k)
        print(
            f"{d}/: {len(fa)} files, {byte} byte-identical, {tens} safetensors with"
            f" equal tensors, .bpk differing in bytes: {bpk}, other differences: {other}"
        )
        same &= not other
    return 0 if same else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
