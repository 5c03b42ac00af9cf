#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""End-to-end test of diverlinkd through its public gRPC API.

An independent Python client: it generates its stubs at test time from
proto/diverlink/v1/diverlink.proto, starts its own diverlinkd on a free port
and talks to it over gRPC only.

    /usr/bin/python3 tests/e2e/e2e_test.py [--server=PATH] [--proto_root=DIR]
                                           [unittest options]

Run it with /usr/bin/python3: it needs Debian's python3-grpcio (and
python3-grpc-tools or protobuf-compiler-grpc for the stubs). --server and
--proto_root default to $DIVERLINK_SERVER and $DIVERLINK_PROTO_ROOT, then to
build/server/diverlinkd and proto/ of this checkout.
"""

import argparse
import importlib
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

try:
    import grpc
except ImportError as error:  # Reported by main() and setUpClass().
    grpc = None
    GRPC_IMPORT_ERROR = error

REPO_ROOT = os.path.abspath(
    os.path.join(os.path.dirname(__file__), "..", ".."))
PROTO_FILE = os.path.join("diverlink", "v1", "diverlink.proto")
# google/protobuf/*.proto (Debian's libprotobuf-dev).
SYSTEM_PROTO_INCLUDE = "/usr/include"
GRPC_PYTHON_PLUGIN = "/usr/bin/grpc_python_plugin"

# Every RPC of a test shares one deadline, so that no test can hang.
TEST_DEADLINE_S = 30.0
SERVER_START_TIMEOUT_S = 30.0
SERVER_STOP_TIMEOUT_S = 20.0

HOLD_FRAMES = 10  # The server's default hold (gestures.md: N = 10).
GAP_FRAMES = 2    # Frames with no client_token between two tokens.
FRAME_INTERVAL_NS = 100_000_000  # capture_time advances 100 ms per frame.
START_TIME_NS = 1_700_000_000 * 1_000_000_000
INVALID_ARGUMENT = 3  # google.rpc.Code

# Set by main() from the command line; otherwise the environment or the
# defaults apply (e.g. under `python3 -m unittest`).
SETTINGS = {}

# The generated modules diverlink.v1.diverlink_pb2 and _pb2_grpc, imported by
# E2ETest.setUpClass.
pb = None
pb_grpc = None

# Gestures of gestures.md by class id (0-5) or name, as Gesture enum names.
GESTURE_NAMES = {
    0: "GESTURE_ZERO", 1: "GESTURE_ONE", 2: "GESTURE_TWO",
    3: "GESTURE_THREE", 4: "GESTURE_FOUR", 5: "GESTURE_FIVE",
    "left": "GESTURE_LEFT", "right": "GESTURE_RIGHT",
    "pic": "GESTURE_PIC", "ok": "GESTURE_OK",
}

STOP, CONTD, GO = (0, 0), ("pic", 0), ("ok", "ok")
HOVER, FOLLOW, EXEC = (5, 5), (5, 1), ("pic", 2)
SNAP, AND, DECREASE = ("pic", "pic"), ("pic", "ok"), ("left", "pic")


def num(n):
    """The pair {ok, n}: NUM n."""
    return ("ok", n)


def param(n):
    """The pair {n, pic}: PARAM n."""
    return (n, "pic")


def clause(task, program=None, parameter=None, action="", duration_s=None):
    """An expected clause, in the form clause_summary() returns."""
    return {"task": task, "program": program, "parameter": parameter,
            "action": action, "duration_s": duration_s}


# The six test instructions of gestures.md: token pairs, text, kind, clauses
# and the (name, value) of every accepted token (value -1: carries none).
TEST_INSTRUCTIONS = [
    ([STOP, HOVER, num(5), GO], "STOP HOVER 50s GO", "STOP",
     [clause("HOVER", duration_s=50)],
     [("STOP", -1), ("HOVER", -1), ("NUM", 5), ("GO", -1)]),
    ([CONTD, SNAP, num(2), GO], "CONTD SNAP 20s GO", "CONTD",
     [clause("SNAP", duration_s=20)],
     [("CONTD", -1), ("SNAP", -1), ("NUM", 2), ("GO", -1)]),
    ([CONTD, param(3), DECREASE, GO], "CONTD PARAM 3 DECREASE GO", "CONTD",
     [clause("PARAM", parameter=3, action="DECREASE")],
     [("CONTD", -1), ("PARAM", 3), ("DECREASE", -1), ("GO", -1)]),
    ([STOP, EXEC, num(1), GO], "STOP EXEC 1 GO", "STOP",
     [clause("EXEC", program=1)],
     [("STOP", -1), ("EXEC", -1), ("NUM", 1), ("GO", -1)]),
    ([STOP, EXEC, num(2), AND, SNAP, GO], "STOP EXEC 2 AND SNAP GO", "STOP",
     [clause("EXEC", program=2), clause("SNAP")],
     [("STOP", -1), ("EXEC", -1), ("NUM", 2), ("AND", -1), ("SNAP", -1),
      ("GO", -1)]),
    ([STOP, SNAP, num(5), AND, FOLLOW, GO], "STOP SNAP 50s AND FOLLOW GO",
     "STOP",
     [clause("SNAP", duration_s=50), clause("FOLLOW")],
     [("STOP", -1), ("SNAP", -1), ("NUM", 5), ("AND", -1), ("FOLLOW", -1),
      ("GO", -1)]),
]

# Instruction token names of the pairs above, for the per-frame checks.
TOKEN_NAMES = {STOP: "STOP", CONTD: "CONTD", GO: "GO", HOVER: "HOVER",
               FOLLOW: "FOLLOW", EXEC: "EXEC", SNAP: "SNAP", AND: "AND",
               DECREASE: "DECREASE", num(1): "NUM", num(2): "NUM",
               num(5): "NUM", param(3): "PARAM"}


def setting(name, env, default):
    """A --name from main(), else $env, else default."""
    return SETTINGS.get(name) or os.environ.get(env) or default


def generate_stubs(proto_root, out_dir):
    """Generates the Python stubs of diverlink.proto under out_dir.

    Tries `python3 -m grpc_tools.protoc` (Debian python3-grpc-tools) first:
    it is the gRPC project's own generator and ships with the same Python
    as the grpc runtime. Debian's python3-grpc-tools is old (1.14), so when
    it is missing, fails, or writes modules this protobuf runtime will not
    import, falls back to the system protoc with grpc_python_plugin
    (Debian protobuf-compiler-grpc). Returns a description of the generator
    that was used; raises RuntimeError when neither works.

    On Debian 12 (python3-grpcio 1.51, python3-protobuf 4.21) the first one
    is used: its old-style generated modules import and work with that
    runtime. setUpClass prints which one it was.
    """
    common = ["-I" + proto_root, "-I" + SYSTEM_PROTO_INCLUDE,
              "--python_out=.", "--grpc_python_out=.",
              os.path.join(proto_root, PROTO_FILE)]
    # sys.executable is /usr/bin/python3 when run as documented; using it
    # keeps the generator and the runtime of one Python installation.
    generators = [
        ("grpc_tools.protoc of " + sys.executable,
         [sys.executable, "-m", "grpc_tools.protoc"] + common),
        ("protoc with " + GRPC_PYTHON_PLUGIN,
         ["protoc", "--plugin=protoc-gen-grpc_python=" + GRPC_PYTHON_PLUGIN]
         + common),
    ]
    failures = []
    for i, (name, command) in enumerate(generators):
        work = os.path.join(out_dir, "try%d" % i)
        os.makedirs(work)
        try:
            run = subprocess.run(command, cwd=work, capture_output=True,
                                 text=True, timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired) as error:
            failures.append("%s: %s" % (name, error))
            continue
        if run.returncode != 0:
            failures.append("%s: exit %d: %s" % (name, run.returncode,
                                                  run.stderr.strip()))
            continue
        package = os.path.join(work, "diverlink", "v1")
        for directory in (os.path.dirname(package), package):
            open(os.path.join(directory, "__init__.py"), "a").close()
        check = subprocess.run(
            [sys.executable, "-c", "import diverlink.v1.diverlink_pb2_grpc"],
            cwd=work, capture_output=True, text=True, timeout=60, check=False)
        if check.returncode != 0:
            failures.append("%s: generated modules do not import: %s"
                            % (name, check.stderr.strip()))
            continue
        sys.path.insert(0, work)
        return name
    raise RuntimeError("cannot generate the Python stubs:\n  "
                       + "\n  ".join(failures))


def token(pair):
    """A GestureToken {left, right} from a pair of gestures.md names."""
    left, right = pair
    return pb.GestureToken(left=pb.Gesture.Value(GESTURE_NAMES[left]),
                           right=pb.Gesture.Value(GESTURE_NAMES[right]))


def clause_summary(c):
    """A Clause as a dict comparable with clause()."""
    argument = c.WhichOneof("argument")
    duration = None
    if c.HasField("duration"):
        duration = c.duration.seconds + c.duration.nanos / 1e9
    return {"task": c.task,
            "program": c.program if argument == "program" else None,
            "parameter": c.parameter if argument == "parameter" else None,
            "action": c.action, "duration_s": duration}


def accepted(result):
    """Names of the tokens a FrameResult's events accepted."""
    return [e.token.name for e in result.events
            if e.kind == pb.DecoderEvent.TOKEN_ACCEPTED]


class FrameSource:
    """Numbers frames from 1 and stamps capture times 100 ms apart."""

    def __init__(self):
        self.sequence = 0

    def frame(self, pair=None, sequence=None, **fields):
        """The next frame; pair sets client_token. Fields go to Frame."""
        self.sequence += 1
        if sequence is None:
            sequence = self.sequence
        frame = pb.Frame(sequence=sequence, **fields)
        frame.capture_time.FromNanoseconds(
            START_TIME_NS + self.sequence * FRAME_INTERVAL_NS)
        if pair is not None:
            frame.client_token.CopyFrom(token(pair))
        return frame

    def sign(self, pairs):
        """Frames that sign pairs: each held HOLD_FRAMES frames, then a gap.

        Returns (frame, name) tuples; name is the instruction token the
        frame's result must accept (on the last frame of each hold), or None.
        """
        frames = []
        for pair in pairs:
            for i in range(HOLD_FRAMES):
                name = TOKEN_NAMES[pair] if i == HOLD_FRAMES - 1 else None
                frames.append((self.frame(pair), name))
            frames.extend((self.frame(), None) for _ in range(GAP_FRAMES))
        return frames


class SessionStream:
    """One StreamSession call whose requests are fed through a queue."""

    _END = object()

    def __init__(self, stub, open_session, timeout):
        self._requests = queue.Queue()
        self._requests.put(pb.StreamSessionRequest(open=open_session))
        self.call = stub.StreamSession(self._request_iterator(),
                                       timeout=timeout)
        first = next(self.call)
        if first.WhichOneof("response") != "opened":
            raise AssertionError("first response is not `opened`: %s" % first)
        self.opened = first.opened

    def _request_iterator(self):
        """Yields the queued requests until _END."""
        while True:
            request = self._requests.get()
            if request is self._END:
                return
            yield request

    def put(self, frame):
        """Queues a frame without waiting for its result."""
        self._requests.put(pb.StreamSessionRequest(frame=frame))

    def send(self, frame):
        """Sends one frame and returns its FrameResult."""
        self.put(frame)
        return self.next_result()

    def next_result(self):
        """The next response, which must be a result."""
        try:
            response = next(self.call)
        except StopIteration:
            raise AssertionError("the stream ended early: %s %s" % (
                self.call.code(), self.call.details())) from None
        if response.WhichOneof("response") != "result":
            raise AssertionError("expected a result, got: %s" % response)
        return response.result

    def finish(self):
        """Ends the requests; returns the remaining results once it ended."""
        self._requests.put(self._END)
        rest = []
        for response in self.call:
            if response.WhichOneof("response") != "result":
                raise AssertionError("expected a result, got: %s" % response)
            rest.append(response.result)
        return rest

    def cancel(self):
        """Cancels the call (cleanup after a failed test)."""
        self._requests.put(self._END)
        self.call.cancel()


class E2ETest(unittest.TestCase):
    """diverlinkd end to end: one server per class, one session per test.

    setUpClass generates the stubs, starts diverlinkd on a free port and
    connects; tearDownClass stops it with SIGTERM and checks that it exits 0.
    Every RPC of a test runs under one TEST_DEADLINE_S deadline.
    """

    @classmethod
    def setUpClass(cls):
        global pb, pb_grpc
        if grpc is None:
            raise RuntimeError("%s cannot import grpc (%s): install Debian's "
                               "python3-grpcio and run with /usr/bin/python3"
                               % (sys.executable, GRPC_IMPORT_ERROR))
        server = setting("server", "DIVERLINK_SERVER",
                         os.path.join(REPO_ROOT, "build", "server",
                                      "diverlinkd"))
        proto_root = setting("proto_root", "DIVERLINK_PROTO_ROOT",
                             os.path.join(REPO_ROOT, "proto"))
        if not os.access(server, os.X_OK):
            raise RuntimeError("no server binary at %s (use --server)"
                               % server)

        cls.tmp = tempfile.mkdtemp(prefix="diverlink-e2e-")
        cls.addClassCleanup(shutil.rmtree, cls.tmp, ignore_errors=True)
        generator = generate_stubs(os.path.abspath(proto_root),
                                   os.path.join(cls.tmp, "stubs"))
        print("\ne2e: stubs generated with %s" % generator, file=sys.stderr)
        pb = importlib.import_module("diverlink.v1.diverlink_pb2")
        pb_grpc = importlib.import_module("diverlink.v1.diverlink_pb2_grpc")

        port_file = os.path.join(cls.tmp, "port")
        cls.log_path = os.path.join(cls.tmp, "diverlinkd.log")
        with open(cls.log_path, "wb") as log:
            cls.server = subprocess.Popen(
                [server, "--listen=127.0.0.1:0", "--port_file=" + port_file],
                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        cls.addClassCleanup(cls._kill_server)
        port = cls._wait_for_port(port_file)

        cls.channel = grpc.insecure_channel(
            "127.0.0.1:%d" % port, options=[("grpc.enable_http_proxy", 0)])
        cls.addClassCleanup(cls.channel.close)
        grpc.channel_ready_future(cls.channel).result(
            timeout=SERVER_START_TIMEOUT_S)
        cls.stub = pb_grpc.DiverLinkStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.server.send_signal(signal.SIGTERM)
        try:
            code = cls.server.wait(timeout=SERVER_STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                "diverlinkd did not exit %ds after SIGTERM\n%s"
                % (SERVER_STOP_TIMEOUT_S, cls._log_tail())) from None
        if code != 0:
            raise AssertionError(
                "diverlinkd exited %d after SIGTERM, not 0\n%s"
                % (code, cls._log_tail()))

    @classmethod
    def _wait_for_port(cls, port_file):
        limit = time.monotonic() + SERVER_START_TIMEOUT_S
        while time.monotonic() < limit:
            if cls.server.poll() is not None:
                raise RuntimeError("diverlinkd exited %d at start\n%s"
                                   % (cls.server.returncode, cls._log_tail()))
            try:
                with open(port_file) as f:
                    text = f.read()
                if text.endswith("\n"):
                    return int(text)
            except FileNotFoundError:
                pass
            time.sleep(0.05)
        raise RuntimeError("diverlinkd wrote no port file in %ds\n%s"
                           % (SERVER_START_TIMEOUT_S, cls._log_tail()))

    @classmethod
    def _kill_server(cls):
        if cls.server.poll() is None:
            cls.server.kill()
            cls.server.wait()

    @classmethod
    def _log_tail(cls, lines=30):
        with open(cls.log_path, errors="replace") as f:
            return "diverlinkd log (last %d lines):\n%s" % (
                lines, "".join(f.readlines()[-lines:]))

    # -- helpers ------------------------------------------------------------

    def setUp(self):
        self.deadline = time.monotonic() + TEST_DEADLINE_S

    def timeout(self):
        """Seconds left of this test's deadline, for an RPC's timeout."""
        left = self.deadline - time.monotonic()
        if left <= 0:
            self.fail("test deadline of %ds passed" % TEST_DEADLINE_S)
        return left

    def open_stream(self, session_id, **fields):
        """Opens a StreamSession for session_id; cancelled after the test."""
        stream = SessionStream(
            self.stub, pb.OpenSession(session_id=session_id, **fields),
            self.timeout())
        self.addCleanup(stream.cancel)
        return stream

    def get_session(self, session_id):
        """GetSession of sessions/<session_id>."""
        return self.stub.GetSession(
            pb.GetSessionRequest(name="sessions/" + session_id),
            timeout=self.timeout())

    def assert_ok_results(self, frames, results):
        """One OK result per frame, in order, accepting the expected tokens.

        frames are FrameSource.sign() tuples. Returns the instructions.
        """
        self.assertEqual([r.sequence for r in results],
                         [f.sequence for f, _ in frames])
        instructions = []
        for (frame, name), result in zip(frames, results):
            where = "frame %d" % frame.sequence
            self.assertEqual(result.status.code, 0,
                             "%s: %s" % (where, result.status.message))
            self.assertEqual(result.capture_time, frame.capture_time, where)
            self.assertEqual(result.decoder.hold_frames, HOLD_FRAMES, where)
            self.assertEqual(accepted(result), [name] if name else [], where)
            if frame.HasField("client_token"):
                self.assertEqual(result.observed_token, frame.client_token,
                                 where)
            else:
                self.assertFalse(result.HasField("observed_token"), where)
            if result.HasField("instruction"):
                self.assertEqual(name, "GO",
                                 "%s: instruction not on GO" % where)
                self.assertEqual(result.instruction.sequence, frame.sequence,
                                 where)
                self.assertEqual(result.instruction.complete_time,
                                 frame.capture_time, where)
                instructions.append(result.instruction)
            else:
                self.assertNotEqual(name, "GO",
                                    "%s: GO without instruction" % where)
        return instructions

    def assert_instruction(self, instruction, instruction_id, text, kind,
                           clauses, tokens):
        """instruction has these fields (clauses as clause() dicts)."""
        self.assertEqual(instruction.text, text)
        self.assertEqual(instruction.instruction_id, instruction_id, text)
        self.assertEqual(instruction.kind, kind, text)
        self.assertEqual([clause_summary(c) for c in instruction.clauses],
                         clauses, text)
        self.assertEqual([(t.name, t.value) for t in instruction.tokens],
                         tokens, text)

    def assert_rejected(self, result, frame, before):
        """result rejects frame with INVALID_ARGUMENT and changes nothing."""
        where = "bad frame %d" % frame.sequence
        self.assertEqual(result.sequence, frame.sequence, where)
        self.assertEqual(result.status.code, INVALID_ARGUMENT, where)
        self.assertTrue(result.status.message, where)
        self.assertEqual(list(result.events), [], where)
        self.assertFalse(result.HasField("instruction"), where)
        self.assertFalse(result.HasField("observed_token"), where)
        self.assertEqual(result.decoder, before.decoder, where)

    # -- tests --------------------------------------------------------------

    def test_six_test_instructions(self):
        """gestures.md's six test instructions over one stream."""
        stream = self.open_stream("e2e-six")
        self.assertFalse(stream.opened.resumed)
        self.assertEqual(stream.opened.session.decoder_config.hold_frames,
                         HOLD_FRAMES)
        source = FrameSource()
        frames = []
        for pairs, *_ in TEST_INSTRUCTIONS:
            frames.extend(source.sign(pairs))
        for frame, _ in frames:  # All queued at once: results stay in order.
            stream.put(frame)
        results = [stream.next_result() for _ in frames]
        self.assertEqual(stream.finish(), [])
        self.assertEqual(stream.call.code(), grpc.StatusCode.OK)

        instructions = self.assert_ok_results(frames, results)
        self.assertEqual([i.text for i in instructions],
                         [t[1] for t in TEST_INSTRUCTIONS])
        for number, (instruction, expected) in enumerate(
                zip(instructions, TEST_INSTRUCTIONS), start=1):
            self.assert_instruction(instruction, number, *expected[1:])
        self.assertEqual(results[-1].decoder.state, "IDLE")
        self.assertEqual(list(results[-1].decoder.accepted_tokens), [])

    def test_bad_frames_do_not_break_the_stream(self):
        """Rejected frames inside held tokens count for nothing."""
        stream = self.open_stream("e2e-bad-frames")
        source = FrameSource()
        garbage_jpeg = pb.Image(encoding=pb.Image.JPEG,
                                data=b"this is not a JPEG image" * 8)
        # Which bad frame goes after how many good frames of which token.
        bad_frames = {
            (0, 4): lambda: source.frame(client_token=pb.GestureToken(
                left=42, right=pb.GESTURE_ZERO)),
            (1, 5): lambda: source.frame(HOVER, image=garbage_jpeg),
            # Sequence of the last accepted frame, inside the last-but-one
            # frame of the NUM hold: counted, it would accept NUM early.
            (2, HOLD_FRAMES - 1): lambda: source.frame(
                num(5), sequence=source.sequence),
        }
        pairs = TEST_INSTRUCTIONS[0][0]
        good = {}  # Token index -> results of its held frames.
        previous = None
        sent = rejected = 0
        instructions = []
        for index, pair in enumerate(pairs):
            for held in range(HOLD_FRAMES + GAP_FRAMES):
                if (index, held) in bad_frames:
                    bad = bad_frames[(index, held)]()
                    self.assert_rejected(stream.send(bad), bad, previous)
                    sent += 1
                    rejected += 1
                holding = held < HOLD_FRAMES
                frame = source.frame(pair if holding else None)
                name = TOKEN_NAMES[pair] if held == HOLD_FRAMES - 1 else None
                result = stream.send(frame)
                sent += 1
                instructions += self.assert_ok_results([(frame, name)],
                                                       [result])
                if holding:
                    good.setdefault(index, []).append(result)
                previous = result

        for index, results in good.items():
            self.assertEqual([r.decoder.held_frames for r in results[:-1]],
                             list(range(1, HOLD_FRAMES)), "token %d" % index)
        self.assertEqual(len(instructions), 1)
        self.assert_instruction(instructions[0], 1, *TEST_INSTRUCTIONS[0][1:])
        self.assertEqual(stream.finish(), [])
        stats = self.get_session("e2e-bad-frames").stats
        self.assertEqual(stats.frames_rejected, rejected)
        self.assertEqual(stats.frames_received, sent)
        self.assertEqual(stats.instructions_emitted, 1)

    def test_reconnect_resumes_decoder_state(self):
        """A new stream with the same id continues the partial instruction."""
        source = FrameSource()
        first = self.open_stream("e2e-resume")
        self.assertFalse(first.opened.resumed)
        frames = source.sign([STOP, HOVER])
        results = [first.send(f) for f, _ in frames]
        self.assertEqual(self.assert_ok_results(frames, results), [])
        self.assertEqual(first.finish(), [])
        self.assertEqual(first.call.code(), grpc.StatusCode.OK)
        self.assertEqual(self.get_session("e2e-resume").state,
                         pb.Session.DETACHED)

        second = self.open_stream("e2e-resume")
        self.assertTrue(second.opened.resumed)
        session = second.opened.session
        self.assertEqual(session.name, "sessions/e2e-resume")
        self.assertEqual(session.state, pb.Session.ATTACHED)
        self.assertEqual([t.name for t in session.decoder.accepted_tokens],
                         ["STOP", "HOVER"])
        self.assertEqual(session.stats.reconnects, 1)
        # Sequences must increase across reconnects too.
        stale = pb.Frame(sequence=frames[-1][0].sequence,
                         client_token=token(num(5)))
        self.assert_rejected(second.send(stale), stale, results[-1])

        frames = source.sign([num(5), GO])
        results = [second.send(f) for f, _ in frames]
        instructions = self.assert_ok_results(frames, results)
        self.assertEqual(len(instructions), 1)
        self.assert_instruction(instructions[0], 1, *TEST_INSTRUCTIONS[0][1:])
        self.assertEqual(second.finish(), [])

    def test_get_and_list_sessions(self):
        """GetSession and ListSessions show a session by its resource name."""
        robot = pb.RobotInfo(robot_id="e2e-robot")
        stream = self.open_stream("e2e-inspect", robot=robot)
        source = FrameSource()
        pairs, text = TEST_INSTRUCTIONS[3][:2]
        frames = source.sign(pairs)
        self.assert_ok_results(frames, [stream.send(f) for f, _ in frames])

        session = self.get_session("e2e-inspect")
        self.assertEqual(session.name, "sessions/e2e-inspect")
        self.assertEqual(session.session_id, "e2e-inspect")
        self.assertEqual(session.state, pb.Session.ATTACHED)
        self.assertEqual(session.robot.robot_id, "e2e-robot")
        self.assertEqual(session.decoder_config.grammar_name, "default")
        self.assertEqual(session.decoder_config.hold_frames, HOLD_FRAMES)
        self.assertEqual(session.decoder.state, "IDLE")
        self.assertEqual(session.stats.frames_received, len(frames))
        self.assertEqual(session.stats.instructions_emitted, 1)
        self.assertEqual([i.text for i in session.recent_instructions], [text])

        listed = self.stub.ListSessions(pb.ListSessionsRequest(),
                                        timeout=self.timeout())
        names = [s.name for s in listed.sessions]
        self.assertIn("sessions/e2e-inspect", names)
        self.assertEqual(names, ["sessions/" + s.session_id
                                 for s in listed.sessions])
        self.assertEqual(names, sorted(names))
        self.assertEqual(listed.next_page_token, "")
        mine = [s for s in listed.sessions if s.session_id == "e2e-inspect"][0]
        self.assertEqual(mine.state, pb.Session.ATTACHED)
        self.assertEqual(mine.stats.frames_received, len(frames))

        paged, page_token = [], ""
        for _ in range(len(names) + 1):
            page = self.stub.ListSessions(
                pb.ListSessionsRequest(page_size=1, page_token=page_token),
                timeout=self.timeout())
            self.assertLessEqual(len(page.sessions), 1)
            paged += [s.name for s in page.sessions]
            page_token = page.next_page_token
            if not page_token:
                break
        self.assertEqual(paged, names)

        self.assertEqual(stream.finish(), [])
        session = self.get_session("e2e-inspect")
        self.assertEqual(session.state, pb.Session.DETACHED)
        self.assertTrue(session.HasField("expire_time"))

        for name, code in (
                ("sessions/e2e-no-such-session", grpc.StatusCode.NOT_FOUND),
                ("e2e-inspect", grpc.StatusCode.INVALID_ARGUMENT)):
            with self.assertRaises(grpc.RpcError) as raised:
                self.stub.GetSession(pb.GetSessionRequest(name=name),
                                     timeout=self.timeout())
            self.assertEqual(raised.exception.code(), code, name)


def main():
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n")[0], add_help=False)
    parser.add_argument("--server", help="diverlinkd binary")
    parser.add_argument("--proto_root", help="directory holding diverlink/v1/")
    args, rest = parser.parse_known_args()
    SETTINGS.update(server=args.server, proto_root=args.proto_root)
    if grpc is None:
        sys.exit("e2e_test: %s cannot import grpc (%s): install Debian's "
                 "python3-grpcio and run with /usr/bin/python3"
                 % (sys.executable, GRPC_IMPORT_ERROR))
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
