#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Per-class accuracy and the confusion matrix of a trained gesture CNN
(weights.pt of train_gesture.py, or an export such as the shipped
models/gesture-cnn/model.onnx) on truth crops, the served crop rule:

  /usr/bin/python3 training/eval_gesture.py --weights=models/gesture-cnn/model.onnx \\
      --data=sim:/data/gesture/val [--held_only] [--json=OUT.json]

--held_only leaves out the hands of transition frames (the shapes between
two held tokens), i.e. keeps the hands the decoder reads a token from.
"""

import argparse
import json
import os
import sys

import cv2
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import datasets  # noqa: E402
import export  # noqa: E402
import models  # noqa: E402
import train_gesture as tg  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--data", action="append", required=True, help="data source (repeatable)")
    ap.add_argument("--held_only", action="store_true")
    ap.add_argument("--crop_scale", type=float, default=tg.CROP_SCALE)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default="", help="also write the report here")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)

    def read_sim(root):
        return datasets.read_sim_hands(root, transitions=not args.held_only)
    try:
        samples = datasets.read_sources(args.data, read_sim)
    except ValueError as e:
        raise SystemExit(str(e)) from e
    images, labels = tg.load_crops(tg.hands(samples), args.crop_scale)
    model = models.GestureNet(len(tg.GESTURES))
    export.load_weights(model, args.weights)
    report = tg.accuracy_report(tg.predict(model, images), labels)
    title = " + ".join(args.data) + (" (held tokens only)" if args.held_only else "")
    tg.print_report(title, report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
