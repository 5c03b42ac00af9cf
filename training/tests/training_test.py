#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Tests of training/: the annotation readers on small files written here,
a one-step smoke run of train_diver.py for each architecture on a tiny sim
data set, and the SSD and YOLO layout examples of export_layout_examples.py;
the C++ onnx_detector_test then loads their exports.

  /usr/bin/python3 training/tests/training_test.py --synth=build/sim/diverlink-synth \\
      --export_dir=build/training-smoke
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import unittest

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
TRAINING = os.path.dirname(HERE)
sys.path.insert(0, TRAINING)
import datasets  # noqa: E402
import export  # noqa: E402
import export_layout_examples as examples  # noqa: E402

ARGS = None


def write_image(path, width=64, height=48):
    cv2.imwrite(path, np.full((height, width, 3), 90, np.uint8))


class YoloReaderTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        d = self.dir.name
        os.makedirs(os.path.join(d, "images"))
        os.makedirs(os.path.join(d, "labels"))
        write_image(os.path.join(d, "images", "a.jpg"))
        write_image(os.path.join(d, "images", "b.png"))
        with open(os.path.join(d, "names.txt"), "w") as f:
            f.write("diver\nrobot\n")
        self.paths = [os.path.join(d, p) for p in ("images", "labels", "names.txt")]

    def tearDown(self):
        self.dir.cleanup()

    def write_labels(self, text):
        with open(os.path.join(self.dir.name, "labels", "a.txt"), "w") as f:
            f.write(text)

    def test_reads_boxes_in_pixels(self):
        self.write_labels("0 0.5 0.5 0.25 0.5\n1 0.25 0.25 0.5 0.5\n")
        samples = datasets.read_yolo(*self.paths)
        self.assertEqual([os.path.basename(s.image) for s in samples], ["a.jpg", "b.png"])
        a = samples[0]
        self.assertEqual((a.width, a.height), (64, 48))
        self.assertEqual(a.boxes[0], datasets.Box("diver", 24, 12, 40, 36))
        self.assertEqual(a.boxes[1], datasets.Box("robot", 0, 0, 32, 24))
        self.assertEqual(samples[1].boxes, [])  # No label file: no boxes.

    def test_unknown_class_names_the_line(self):
        self.write_labels("0 0.5 0.5 0.1 0.1\n7 0.5 0.5 0.1 0.1\n")
        with self.assertRaisesRegex(datasets.LabelError, r"a\.txt:2: class 7 outside 0-1"):
            datasets.read_yolo(*self.paths)

    def test_short_line_is_refused(self):
        self.write_labels("0 0.5 0.5\n")
        with self.assertRaisesRegex(datasets.LabelError, r"a\.txt:1: want 'class cx cy w h'"):
            datasets.read_yolo(*self.paths)


class CocoReaderTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        write_image(os.path.join(self.dir.name, "f1.jpg"))
        write_image(os.path.join(self.dir.name, "f2.jpg"))
        self.coco = {
            "images": [{"id": 2, "file_name": "f2.jpg", "width": 64, "height": 48},
                       {"id": 1, "file_name": "f1.jpg", "width": 64, "height": 48}],
            "categories": [{"id": 5, "name": "diver"}, {"id": 9, "name": "robot"}],
            "annotations": [
                {"id": 1, "image_id": 1, "category_id": 5, "bbox": [10, 5, 20, 30]},
                {"id": 2, "image_id": 1, "category_id": 9, "bbox": [0, 0, 4, 4], "iscrowd": 1},
                {"id": 3, "image_id": 2, "category_id": 9, "bbox": [1, 2, 3, 4]}]}

    def tearDown(self):
        self.dir.cleanup()

    def read(self):
        path = os.path.join(self.dir.name, "instances.json")
        with open(path, "w") as f:
            json.dump(self.coco, f)
        return datasets.read_coco(path, self.dir.name)

    def test_reads_boxes_and_skips_crowds(self):
        samples = self.read()
        self.assertEqual([os.path.basename(s.image) for s in samples], ["f1.jpg", "f2.jpg"])
        self.assertEqual(samples[0].boxes, [datasets.Box("diver", 10, 5, 30, 35)])
        self.assertEqual(samples[1].boxes, [datasets.Box("robot", 1, 2, 4, 6)])

    def test_unknown_category_is_refused(self):
        self.coco["annotations"][0]["category_id"] = 77
        with self.assertRaisesRegex(datasets.LabelError, "annotation 0 names unknown category 77"):
            self.read()

    def test_broken_json_names_the_file(self):
        path = os.path.join(self.dir.name, "instances.json")
        with open(path, "w") as f:
            f.write("{not json")
        with self.assertRaisesRegex(datasets.LabelError, "instances.json"):
            datasets.read_coco(path, self.dir.name)


class SmokeRunTest(unittest.TestCase):
    """One optimiser step per architecture, then the export; the C++ test
    compares the exported networks with the reference outputs written here."""

    def test_one_step_per_architecture(self):
        if not ARGS.synth:
            self.skipTest("no --synth binary given")
        data = os.path.join(ARGS.export_dir, "data")
        for split in ("train", "val"):
            subprocess.run([ARGS.synth, "dataset", "--kind=swimmer", f"--split={split}",
                            "--episodes=1", "--frames=2", "--width=320", "--height=240",
                            f"--out={data}"], check=True, stdout=subprocess.DEVNULL)
        for arch in ("compact", "paper"):
            out = os.path.join(ARGS.export_dir, arch)
            subprocess.run([sys.executable, os.path.join(TRAINING, "train_diver.py"),
                            f"--arch={arch}", f"--train=sim:{data}/train", f"--val=sim:{data}/val",
                            "--epochs=1", "--max_steps=1", "--batch=2", "--no_weights", f"--out={out}"],
                           check=True, stdout=subprocess.DEVNULL)
            for name in ("model.onnx", "model.textproto", "reference.yml", "metrics.json"):
                self.assertTrue(os.path.exists(os.path.join(out, name)), f"{arch}: no {name}")
            with open(os.path.join(out, "metrics.json")) as f:
                self.assertEqual(json.load(f)["steps"], 1)


class LayoutExamplesTest(unittest.TestCase):
    """The hand-set SSD and YOLO examples find what their docstring says in
    PyTorch, and export for the C++ adapter test."""

    def scores(self, model, image_rgb):
        """Per cell (6 x 8) the diver and robot scores as the C++ decoders
        compute them."""
        outs = export.torch_outputs(model, examples.to_blob(model, image_rgb[None]).numpy())
        if isinstance(model, examples.SsdExample):
            p = outs[1][0]
            diver, robot = p[:, 1], p[:, 2]
        else:
            rows = outs[0][0]
            diver, robot = rows[:, 4] * rows[:, 5], rows[:, 4] * rows[:, 6]
        return diver.reshape(6, 8), robot.reshape(6, 8)

    def test_rectangles_light_up_their_cells(self):
        for cls in examples.EXAMPLES.values():
            model = cls().eval()
            w, h = model.input_size
            cw, ch = w // 8, h // 6
            image = np.full((h, w, 3), 20, np.uint8)
            image[ch:2 * ch, 2 * cw:3 * cw] = 255                 # White: a diver at (1, 2).
            image[4 * ch:5 * ch, 5 * cw:6 * cw] = (255, 230, 0)   # Yellow: a robot at (4, 5).
            diver, robot = self.scores(model, image)
            self.assertGreater(diver[1, 2], 0.9, cls.name)
            self.assertGreater(robot[4, 5], 0.9, cls.name)
            diver[1, 2] = robot[4, 5] = 0
            self.assertLess(max(diver.max(), robot.max()), 0.05, cls.name)

    def test_exports_each_layout(self):
        subprocess.run([sys.executable, os.path.join(TRAINING, "export_layout_examples.py"),
                        f"--out={ARGS.export_dir}"], check=True)
        for layout in examples.EXAMPLES:
            for name in ("model.onnx", "model.textproto", "reference.yml"):
                self.assertTrue(os.path.exists(os.path.join(ARGS.export_dir, layout, name)),
                                f"{layout}: no {name}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--synth", default="")
    parser.add_argument("--export_dir", default=os.path.join(tempfile.gettempdir(), "diverlink-training-smoke"))
    ARGS, rest = parser.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest)
