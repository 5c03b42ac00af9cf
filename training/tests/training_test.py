#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Tests of training/: the annotation readers on small files written here
(diver boxes and gesture-labelled hands), the gesture CNN's crop rule and
its LRN export, a one-step smoke run of train_diver.py for each
architecture and for the gesture detector (--classes=gestures) and of
train_gesture.py on tiny sim data sets, and the SSD and
YOLO layout examples of export_layout_examples.py; the C++
onnx_detector_test and onnx_classifier_test then load their exports.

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
import onnx
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
TRAINING = os.path.dirname(HERE)
sys.path.insert(0, TRAINING)
import datasets  # noqa: E402
import export  # noqa: E402
import export_layout_examples as examples  # noqa: E402
import models  # noqa: E402
import train_diver  # noqa: E402
import train_gesture  # noqa: E402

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


def write_truth(path, frames):
    """A sim truth.jsonl: one line per frame, each (transition, hands) with
    hands as (side, gesture, box, visible_pixels)."""
    with open(path, "w") as f:
        for i, (transition, hands) in enumerate(frames):
            f.write(json.dumps({
                "frame": i, "image": f"{i:06d}.jpg",
                "divers": [{"id": 0, "box": [10, 5, 60, 48], "transition": transition}],
                "hands": [{"diver": 0, "side": side, "gesture": g, "box": box, "visible_pixels": px}
                          for side, g, box, px in hands]}) + "\n")


def write_episode(root, frames):
    """A sim episode folder root/signer-1 with `frames` NNNNNN.jpg images
    (no truth.jsonl yet); returns its path."""
    episode = os.path.join(root, "signer-1")
    os.makedirs(episode)
    for i in range(frames):
        write_image(os.path.join(episode, f"{i:06d}.jpg"))
    return episode


class SimHandsReaderTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.episode = write_episode(self.dir.name, 3)

    def tearDown(self):
        self.dir.cleanup()

    def test_hands_are_named_by_gesture_and_small_ones_skipped(self):
        write_truth(os.path.join(self.episode, "truth.jsonl"), [
            (False, [("left", "ok", [40, 10, 52, 24], 150), ("right", "five", [12, 10, 24, 24], 40)]),
            (True, [("left", "four", [40, 10, 52, 24], 150)]),
            (True, []),  # The arms dropped between two tokens.
        ])
        samples = datasets.read_sim_hands(self.dir.name)
        self.assertEqual([[b.name for b in s.boxes] for s in samples], [["ok"], ["four"], []])
        self.assertEqual(samples[0].boxes[0], datasets.Box("ok", 40, 10, 52, 24))
        self.assertEqual((samples[0].width, samples[0].height), (64, 48))
        held = datasets.read_sim_hands(self.dir.name, transitions=False)
        self.assertEqual([[b.name for b in s.boxes] for s in held], [["ok"], [], []])
        self.assertEqual(train_gesture.hands(samples)[0][1:], ((40, 10, 12, 14), train_gesture.GESTURES.index("ok")))

    def test_bad_line_is_named(self):
        path = os.path.join(self.episode, "truth.jsonl")
        write_truth(path, [(False, [])])
        with open(path, "a") as f:
            f.write('{"frame": 1, "image": "000001.jpg", "hands": [{"diver": 0, "box": [1, 2, 3, 4]}]}\n')
        with self.assertRaisesRegex(datasets.LabelError, r"signer-1/truth\.jsonl:2: .*visible_pixels"):
            datasets.read_sim_hands(self.dir.name)


class ServedHandsReaderTest(unittest.TestCase):
    """diverlink-batch's results over sim episodes: each found box is named
    by the truth hand it overlaps; boxes on nothing are dropped."""

    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.episode = write_episode(self.dir.name, 2)
        write_truth(os.path.join(self.episode, "truth.jsonl"), [
            (False, [("left", "ok", [40, 10, 52, 24], 150), ("right", "five", [12, 10, 24, 24], 150)]),
            (False, [("left", "pic", [40, 10, 52, 24], 40)]),  # Too few pixels to label.
        ])
        self.results = os.path.join(self.dir.name, "results.jsonl")

    def tearDown(self):
        self.dir.cleanup()

    def write_results(self, rows):
        """rows: (frame, [found boxes as (x_min, y_min, x_max, y_max)])."""
        with open(self.results, "w") as f:
            for frame, boxes in rows:
                # As proto JSON writes them: a zero edge is left out.
                hands = [{"gesture": "GESTURE_ZERO",
                          "box": {k: v for k, v in zip(("x_min", "y_min", "x_max", "y_max"), b) if v}}
                         for b in boxes]
                f.write(json.dumps({"recording": f"dir:{self.episode}", "frame": frame,
                                    "result": {"hands": hands} if hands else {}}) + "\n")

    def test_boxes_take_the_overlapped_truth_label(self):
        # The ok box cut to its lower part (IoU 0.57), the five shifted off
        # it (IoU 0.33), a box on nothing; then a hand too small to label;
        # then the five reaching the frame's top (y_min 0, left out).
        self.write_results([(0, [(40, 16, 52, 24), (18, 10, 30, 24), (0, 40, 8, 48)]),
                            (1, [(40, 10, 52, 24)]), (0, [(12, 0, 24, 24)])])
        samples = datasets.read_served_hands(self.results)
        self.assertEqual([s.image for s in samples],
                         [os.path.join(self.episode, f"{i:06d}.jpg") for i in (0, 1, 0)])
        self.assertEqual(samples[0].boxes, [datasets.Box("ok", 40, 16, 52, 24)])
        self.assertEqual(samples[1].boxes, [])
        self.assertEqual(samples[2].boxes, [datasets.Box("five", 12, 0, 24, 24)])
        self.assertEqual((samples[0].width, samples[0].height), (64, 48))
        self.assertEqual(len(datasets.read_sources([f"served:{self.results}"])), 3)

    def test_a_frame_past_the_truth_names_the_line(self):
        self.write_results([(0, []), (5, [(40, 10, 52, 24)])])
        with self.assertRaisesRegex(datasets.LabelError, r"results\.jsonl:2: IndexError"):
            datasets.read_served_hands(self.results)

    def test_a_video_recording_is_refused(self):
        with open(self.results, "w") as f:
            f.write(json.dumps({"recording": "file:dive.mp4", "frame": 0, "result": {}}) + "\n")
        with self.assertRaisesRegex(datasets.LabelError, r"results\.jsonl:1: .*not a dir: episode"):
            datasets.read_served_hands(self.results)


class HandLabelReadersTest(unittest.TestCase):
    """A lab's own hand boxes, YOLO and COCO, with gestures.md's class names;
    other classes (a "diver" box) are not gesture crops."""

    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        d = self.dir.name
        for sub in ("images", "labels"):
            os.makedirs(os.path.join(d, sub))
        write_image(os.path.join(d, "images", "a.jpg"))
        with open(os.path.join(d, "names.txt"), "w") as f:
            f.write("\n".join(train_gesture.GESTURES + ("diver",)) + "\n")
        self.yolo = [os.path.join(d, p) for p in ("images", "labels", "names.txt")]

    def tearDown(self):
        self.dir.cleanup()

    def test_yolo_hands(self):
        with open(os.path.join(self.dir.name, "labels", "a.txt"), "w") as f:
            f.write("6 0.25 0.5 0.125 0.25\n9 0.75 0.5 0.125 0.25\n10 0.5 0.5 1 1\n")
        items = train_gesture.hands(datasets.read_yolo(*self.yolo))
        self.assertEqual([(box, train_gesture.GESTURES[c]) for _, box, c in items],
                         [((12, 18, 8, 12), "left"), ((44, 18, 8, 12), "ok")])

    def test_yolo_bad_class_names_the_line(self):
        with open(os.path.join(self.dir.name, "labels", "a.txt"), "w") as f:
            f.write("6 0.25 0.5 0.125 0.25\n12 0.5 0.5 0.1 0.1\n")
        with self.assertRaisesRegex(datasets.LabelError, r"labels/a\.txt:2: class 12 outside 0-10"):
            datasets.read_yolo(*self.yolo)

    def test_coco_hands(self):
        path = os.path.join(self.dir.name, "instances.json")
        with open(path, "w") as f:
            json.dump({"images": [{"id": 1, "file_name": "a.jpg", "width": 64, "height": 48}],
                       "categories": [{"id": 3, "name": "pic"}, {"id": 4, "name": "right"},
                                      {"id": 5, "name": "diver"}],
                       "annotations": [{"image_id": 1, "category_id": 3, "bbox": [2, 3, 10, 12]},
                                       {"image_id": 1, "category_id": 4, "bbox": [30, 3, 10, 12]},
                                       {"image_id": 1, "category_id": 5, "bbox": [0, 0, 64, 48]}]}, f)
        items = train_gesture.hands(datasets.read_coco(path, os.path.join(self.dir.name, "images")))
        self.assertEqual([(box, train_gesture.GESTURES[c]) for _, box, c in items],
                         [((2, 3, 10, 12), "pic"), ((30, 3, 10, 12), "right")])


class GestureCropTest(unittest.TestCase):
    """train_gesture.crop_square is perception/onnx_classifier.h's
    CropSquare: the same cases as tests/onnx_classifier_test.cc."""

    def coordinates(self):
        ys, xs = np.mgrid[0:10, 0:20]
        return np.dstack([xs, ys, np.full_like(xs, 7)]).astype(np.uint8)

    def test_inside_and_outside_the_frame(self):
        image = self.coordinates()
        crop, origin = train_gesture.crop_square(image, (2, 3, 4, 2), 1.5)
        self.assertEqual((crop.shape, origin), ((6, 6, 3), (1, 1)))
        self.assertEqual(crop[5, 5].tolist(), [6, 6, 7])
        crop, origin = train_gesture.crop_square(image, (10.3, 2.2, 3.4, 5), 1.25)
        self.assertEqual((crop.shape, origin), ((6, 6, 3), (9, 2)))
        crop, origin = train_gesture.crop_square(image, (-3, -3, 4, 4), 2.0)
        self.assertEqual((crop.shape, origin), ((8, 8, 3), (-5, -5)))
        self.assertEqual(crop[0, 0].tolist(), [0, 0, 7])
        self.assertEqual(crop[4, 7].tolist(), [2, 0, 7])
        self.assertEqual(crop[7, 7].tolist(), [2, 2, 7])
        crop, _ = train_gesture.crop_square(image, (18, 8, 4, 4), 1.0)
        self.assertEqual(crop[3, 3].tolist(), [19, 9, 7])

    def test_bad_boxes(self):
        image = self.coordinates()
        for box in ((5, 5, 0, 4), (100, 100, 4, 4), (-30, 2, 4, 4)):
            with self.assertRaises(ValueError):
                train_gesture.crop_square(image, box, 1.25)

    def test_mirroring_swaps_left_and_right_only(self):
        g = train_gesture.GESTURES
        swapped = {g[k]: g[train_gesture.MIRRORED.get(k, k)] for k in range(len(g))}
        self.assertEqual(swapped["left"], "right")
        self.assertEqual(swapped["right"], "left")
        self.assertEqual(sum(a != b for a, b in swapped.items()), 2)


def write_crops(folder, rows):
    """A crop folder as ../shared/data/real/hands lays it out: labels.csv
    (file,class) and the crops, each a 40x40 square of one grey level."""
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, "labels.csv"), "w") as f:
        f.write("# crops written by the test\nfile,class\n")
        for name, label in rows:
            f.write(f"{name},{label}\n")
            cv2.imwrite(os.path.join(folder, name), np.full((40, 40, 3), 100, np.uint8))


class TrainingCropsTest(unittest.TestCase):
    """--train_crops: each crop is taken as the served crop of its hand."""

    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)

    def test_the_box_is_the_crops_centre_at_the_served_scale(self):
        write_crops(self.dir.name, [("a.jpg", "ok"), ("b.jpg", "left"), ("c.jpg", "diver")])
        patches, boxes, labels = train_gesture.load_real_context(self.dir.name, 1.25)
        g = train_gesture.GESTURES
        self.assertEqual(labels.tolist(), [g.index("ok"), g.index("left")])  # Not a gesture: skipped.
        self.assertEqual(patches[0].shape, (40, 40, 3))
        self.assertEqual(boxes[0], (4.0, 4.0, 32.0, 32.0))
        # The served crop of that box is the whole image again.
        crop, origin = train_gesture.crop_square(patches[0], boxes[0], 1.25)
        self.assertEqual((crop.shape, origin), ((40, 40, 3), (0, 0)))

    def test_an_unreadable_crop_names_the_file(self):
        write_crops(self.dir.name, [("a.jpg", "ok")])
        with open(os.path.join(self.dir.name, "a.jpg"), "w") as f:
            f.write("not a jpeg")
        with self.assertRaisesRegex(SystemExit, r"a\.jpg: cannot read the image"):
            train_gesture.load_real_context(self.dir.name, 1.25)

    def test_a_folder_without_gestures_is_refused(self):
        write_crops(self.dir.name, [("a.jpg", "diver")])
        with self.assertRaisesRegex(SystemExit, r"labels\.csv: no labelled crops"):
            train_gesture.load_real_context(self.dir.name, 1.25)

    def test_a_bad_share_is_refused_before_any_data_is_read(self):
        out = os.path.join(self.dir.name, "out")
        run = subprocess.run([sys.executable, os.path.join(TRAINING, "train_gesture.py"),
                              "--train=sim:/nonexistent", "--val=sim:/nonexistent",
                              f"--train_crops={self.dir.name}", "--crops_share=1.5", f"--out={out}"],
                             capture_output=True, text=True)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn("--crops_share must be in [0, 1)", run.stderr)
        self.assertFalse(os.path.exists(out))


class GestureExportTest(unittest.TestCase):
    def test_lrn_exports_as_one_node_that_cv_dnn_reads(self):
        torch.manual_seed(3)
        model = models.GestureNet().eval()
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "g.onnx")
            export.export_onnx(model, path, ("probabilities",))
            ops = [n.op_type for n in onnx.load(path).graph.node]
            self.assertEqual(ops.count("LRN"), 2)
            self.assertNotIn("Pow", ops)
            self.assertEqual(ops[-1], "Softmax")
            net = cv2.dnn.readNetFromONNX(path)
        blob = np.random.default_rng(0).uniform(0, 1, (1, 3, 32, 32)).astype(np.float32)
        net.setInput(blob)
        expected = export.torch_outputs(model, blob)[0]
        self.assertLess(np.abs(net.forward() - expected).max(), 1e-5)
        self.assertAlmostEqual(float(expected.sum()), 1.0, places=5)
        macs, params = models.count_macs_and_params(model)
        self.assertEqual((macs, params), (16647424, 1136714))


class InitFromOnnxTest(unittest.TestCase):
    """Fine-tuning from an export (export.init_from_onnx) starts from the
    exported function."""

    def exported(self, d):
        torch.manual_seed(5)
        model = models.CompactNet(3, (64, 48))
        with torch.no_grad():  # Batch norm as training leaves it, not at identity.
            for bn in [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm2d)]:
                bn.weight.uniform_(0.5, 1.5)
                bn.bias.uniform_(-0.2, 0.2)
                bn.running_mean.uniform_(-0.3, 0.3)
                bn.running_var.uniform_(0.5, 2.0)
        path = os.path.join(d, "m.onnx")
        export.export_onnx(model, path)
        return model, path

    def test_starts_from_the_exported_function(self):
        with tempfile.TemporaryDirectory() as d:
            original, path = self.exported(d)
            blob = torch.rand(8, 3, 48, 64)
            model = models.CompactNet(3, (64, 48))
            export.init_from_onnx(model, path, [blob[:4], blob[4:]])
        expected = export.torch_outputs(original, blob.numpy())
        for got, want in zip(export.torch_outputs(model, blob.numpy()), expected):
            self.assertLess(np.abs(got - want).max(), 1e-4)
        # In training the batch norms see their calibration's statistics.
        model.train()
        with torch.no_grad():
            trained = model(blob)
        for got, want in zip(trained, expected):
            self.assertLess(np.abs(got.numpy() - want).max(), 1e-3)

    def test_another_architecture_is_refused_by_shape(self):
        with tempfile.TemporaryDirectory() as d:
            _, path = self.exported(d)
            with self.assertRaisesRegex(SystemExit, r"convolution 9 is \(3, 48, 1, 1\), the model's \(2, 48, 1, 1\)"):
                export.init_from_onnx(models.CompactNet(2, (64, 48)), path, [torch.rand(1, 3, 48, 64)])
            with self.assertRaisesRegex(SystemExit, r"no initializer 0\.features\.0\.weight: "
                                                    r"not an export of this architecture \(GestureNet\)"):
                export.init_from_onnx(models.GestureNet(), path, [])
            # Its convolutions would be matched in order, its linear layers left out.
            with_linear = torch.nn.Sequential(torch.nn.Conv2d(3, 2, 1), torch.nn.BatchNorm2d(2),
                                              torch.nn.Flatten(), torch.nn.Linear(2 * 48 * 64, 1))
            with self.assertRaisesRegex(SystemExit, "only when it is fully convolutional"):
                export.init_from_onnx(with_linear, path, [])

    def test_the_gesture_cnn_starts_from_its_export(self):
        torch.manual_seed(6)
        original = models.GestureNet()
        blob = torch.rand(4, 3, 32, 32)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "gesture.onnx")
            export.export_onnx(original, path, ("probabilities",))
            model = models.GestureNet()
            export.load_weights(model, path)
            state_path = os.path.join(d, "weights.pt")
            torch.save(original.state_dict(), state_path)
            from_state = models.GestureNet()
            export.load_weights(from_state, state_path)
            with self.assertRaisesRegex(SystemExit, r"0\.classifier\.4\.weight is \(10, 128\), "
                                                    r"the model's \(9, 128\)"):
                export.init_from_onnx(models.GestureNet(9), path, [])
        for name, value in original.state_dict().items():
            self.assertTrue(torch.equal(model.state_dict()[name], value), name)
            self.assertTrue(torch.equal(from_state.state_dict()[name], value), name)
        got, = export.torch_outputs(model, blob.numpy())
        want, = export.torch_outputs(original, blob.numpy())
        self.assertLess(np.abs(got - want).max(), 1e-6)


class SmokeRunTest(unittest.TestCase):
    """One optimiser step per architecture, then the export; the C++ test
    compares the exported networks with the reference outputs written here."""

    def test_flips_swap_left_and_right_gestures_only(self):
        classes, _, mirrored = train_diver.CLASS_SETS["gestures"]
        images = np.zeros((1, 4, 8, 3), np.uint8)
        boxes = [[(classes.index("left"), 1, 0, 3, 2), (classes.index("five"), 5, 0, 7, 2)]]

        class Always:  # A generator whose every draw flips.
            def random(self):
                return 0.0

            def uniform(self, lo, hi):
                return (lo + hi) / 2

        _, flipped = train_diver.augment(images, boxes, Always(), (8, 4), mirrored)
        self.assertEqual(flipped, [[(classes.index("right"), 5, 0, 7, 2), (classes.index("five"), 1, 0, 3, 2)]])

    def test_haze_veils_towards_the_images_own_mean_colour(self):
        images = np.zeros((2, 1, 2, 3), np.uint8)
        images[:, 0, 1] = (200, 100, 40)  # Pixel 0 black: channel means 100, 50, 20.
        boxes = [[(0, 0, 0, 1, 1)], [(0, 0, 0, 1, 1)]]

        class NoFlipMidway:  # Draws that never flip, keep the middle of each range.
            def random(self):
                return 0.9

            def uniform(self, lo, hi):
                return (lo + hi) / 2

        keep = sum(train_diver.HAZE_KEEP) / 2
        plain, _ = train_diver.augment(images, boxes, NoFlipMidway(), (2, 1))
        veiled, kept = train_diver.augment(images, boxes, NoFlipMidway(), (2, 1), haze=1.0)
        np.testing.assert_allclose(plain, images.astype(np.float32))
        mean = np.array([100, 50, 20], np.float32)
        np.testing.assert_allclose(veiled[:, 0, 0], np.tile(mean * (1 - keep), (2, 1)), rtol=1e-5)
        np.testing.assert_allclose(veiled[:, 0, 1], np.tile(mean * (1 + keep), (2, 1)), rtol=1e-5)
        self.assertEqual(kept, boxes)

    def test_a_haze_outside_0_to_1_is_refused_before_any_work(self):
        run = subprocess.run([sys.executable, os.path.join(TRAINING, "train_diver.py"), "--haze=1.5",
                              "--train=sim:/nonexistent", "--val=sim:/nonexistent", "--out=/nonexistent/out"],
                             capture_output=True, text=True)
        self.assertNotEqual(run.returncode, 0)
        self.assertIn("--haze=1.5: want a share in [0, 1]", run.stderr)
        self.assertFalse(os.path.exists("/nonexistent/out"))

    def test_one_step_per_architecture(self):
        if not ARGS.synth:
            self.skipTest("no --synth binary given")
        data = os.path.join(ARGS.export_dir, "data")
        for split in ("train", "val"):
            subprocess.run([ARGS.synth, "dataset", "--kind=swimmer", f"--split={split}",
                            "--episodes=1", "--frames=2", "--width=320", "--height=240",
                            f"--out={data}"], check=True, stdout=subprocess.DEVNULL)
        for arch in ("compact", "paper"):
            self.one_step("train_diver.py", arch, data, f"--arch={arch}", "--batch=2", "--no_weights")

    def one_step(self, script, name, data, *flags):
        """Runs `script` for one step on `data` into export_dir/`name`;
        checks its four files and returns (metrics.json, model.textproto)."""
        out = os.path.join(ARGS.export_dir, name)
        subprocess.run([sys.executable, os.path.join(TRAINING, script), f"--train=sim:{data}/train",
                        f"--val=sim:{data}/val", "--epochs=1", "--max_steps=1", *flags, f"--out={out}"],
                       check=True, stdout=subprocess.DEVNULL)
        for file in ("model.onnx", "model.textproto", "reference.yml", "metrics.json"):
            self.assertTrue(os.path.exists(os.path.join(out, file)), f"{name}: no {file}")
        with open(os.path.join(out, "metrics.json")) as f:
            metrics = json.load(f)
        self.assertEqual(metrics["steps"], 1)
        with open(os.path.join(out, "model.textproto")) as f:
            return metrics, f.read()

    def signer_data(self):
        """One signer episode per split (written once)."""
        data = os.path.join(ARGS.export_dir, "gesture-data")
        for split in ("train", "val"):
            # Twelve frames: past the lead-in (at most 10) into a held token.
            subprocess.run([ARGS.synth, "dataset", "--kind=signer", f"--split={split}",
                            "--episodes=1", "--frames=12", f"--out={data}"],
                           check=True, stdout=subprocess.DEVNULL)
        return data

    def test_one_step_of_the_gesture_detector(self):
        if not ARGS.synth:
            self.skipTest("no --synth binary given")
        metrics, text = self.one_step("train_diver.py", "gesture-detector", self.signer_data(),
                                      "--classes=gestures", "--input=320x240", "--batch=2", "--no_weights")
        self.assertIn("hand_accuracy", metrics["val"])
        self.assertIn("layout: OUTPUT_LAYOUT_CENTER_GRID", text)
        self.assertIn('class_names: "ok"', text)
        self.assertIn("input_width: 320", text)
        # And a fine-tune that starts from that export.
        export_path = os.path.join(ARGS.export_dir, "gesture-detector", "model.onnx")
        metrics, _ = self.one_step("train_diver.py", "gesture-detector-2", self.signer_data(),
                                   "--classes=gestures", "--input=320x240", "--batch=2", "--no_weights",
                                   f"--init={export_path}")
        self.assertIn(f"--init={export_path}", metrics["command"])

    def test_one_step_of_the_gesture_cnn(self):
        if not ARGS.synth:
            self.skipTest("no --synth binary given")
        metrics, text = self.one_step("train_gesture.py", "gesture", self.signer_data(), "--batch=4")
        self.assertEqual(len(metrics["val"]["confusion"]), 10)
        self.assertIn("layout: OUTPUT_LAYOUT_CLASSIFIER", text)
        self.assertEqual(metrics["crops_per_batch"], 0)
        # With crops mixed in: a quarter of the batch of 4.
        crops = os.path.join(ARGS.export_dir, "gesture-crops")
        write_crops(crops, [("a.jpg", "ok"), ("b.jpg", "five")])
        metrics, _ = self.one_step("train_gesture.py", "gesture-crops-run", self.signer_data(), "--batch=4",
                                   f"--train_crops={crops}", "--crops_share=0.25")
        self.assertEqual(metrics["crops_per_batch"], 1)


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
