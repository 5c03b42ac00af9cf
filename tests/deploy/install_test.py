# SPDX-License-Identifier: Apache-2.0
"""The onboard install, end to end.

Installs a build into a temporary prefix with deploy/install.sh (the script
the container image runs), checks the layout and the systemd units
(`systemd-analyze verify`), then starts the units' own ExecStart lines the
way systemd would (EnvironmentFile, $VAR expansion, SIGTERM to stop):
diverlinkd with its metrics endpoint, and the pilot streaming a rendered sim
dive. Meanwhile it scrapes /metrics and checks that the counters move and
that every metric the Grafana dashboard plots is served. Last, it checks
that deploy/bootstrap.sh's runtime package list covers every library the
image's programs link.

    /usr/bin/python3 tests/deploy/install_test.py --repo=. --build=build

Needs Debian's /usr/bin/python3 (python3-yaml for the static checks it
borrows).
"""

import argparse
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.request

SETTINGS = {}


def repo_path(*parts):
    return os.path.join(SETTINGS["repo"], *parts)


def parse_unit(path):
    """{section: {key: [values]}} of a systemd unit file."""
    sections, section = {}, None
    with open(path, encoding="utf-8") as f:
        for raw in f:
            line = raw.strip()
            if not line or line[0] in "#;":
                continue
            if line.startswith("[") and line.endswith("]"):
                section = sections.setdefault(line[1:-1], {})
                continue
            key, _, value = line.partition("=")
            section.setdefault(key.strip(), []).append(value.strip())
    return sections


def read_environment_file(path):
    """KEY=VALUE lines as systemd reads them (quotes removed)."""
    env = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            key, _, value = line.partition("=")
            env[key.strip()] = " ".join(shlex.split(value))
    return env


def command_line(unit, env):
    """The unit's ExecStart as argv: an unbraced $VAR becomes its words, as
    systemd splits it."""
    service = unit["Service"]
    for entry in service.get("EnvironmentFile", []):
        optional = entry.startswith("-")
        path = entry.lstrip("-")
        if os.path.exists(path):
            env.update(read_environment_file(path))
        elif not optional:
            raise AssertionError("EnvironmentFile %s is missing" % path)
    (exec_start,) = service["ExecStart"]
    argv = []
    for word in shlex.split(exec_start):
        match = re.fullmatch(r"\$([A-Za-z_][A-Za-z0-9_]*)", word)
        if match:
            argv += env.get(match.group(1), "").split()
        else:
            argv.append(word)
    return argv


def read_if_present(path):
    """The stripped text of `path`, or "" while it does not exist."""
    try:
        with open(path, encoding="utf-8") as f:
            return f.read().strip()
    except FileNotFoundError:
        return ""


def scrape(address):
    with urllib.request.urlopen("http://%s/metrics" % address,
                                timeout=10) as response:
        assert response.status == 200, response.status
        return response.read().decode("utf-8")


def sample(page, name, labels=""):
    """The value of series `name{labels}` in a scrape, or None."""
    pattern = re.escape(name) + (r"\{" + re.escape(labels) + r"\}"
                                 if labels else "") + r" (\S+)$"
    for line in page.splitlines():
        match = re.match(pattern, line)
        if match:
            return float(match.group(1))
    return None


def wait_for(predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError("timed out waiting for " + what)


class InstallTest(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="diverlink-install-")
        cls.prefix = os.path.join(cls.tmp, "prefix")
        run = subprocess.run(
            [repo_path("deploy", "install.sh"), cls.prefix, SETTINGS["build"]],
            capture_output=True, text=True, check=False)
        if run.returncode != 0:
            raise AssertionError("install.sh failed:\n" + run.stdout +
                                 run.stderr)
        cls.conf = os.path.join(cls.prefix, "etc", "diverlink")
        cls.units = os.path.join(cls.prefix, "lib", "systemd", "system")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def path(self, *parts):
        return os.path.join(self.prefix, *parts)

    def test_layout(self):
        for program in ("diverlinkd", "diverlink-pilot", "diverlink-console",
                        "diverlink-batch", "diverlink-synth"):
            self.assertTrue(os.access(self.path("bin", program), os.X_OK),
                            program)
        for config in ("diverlinkd.textproto", "pilot.textproto",
                       "grammar/default.textproto",
                       "markers/default.textproto"):
            self.assertTrue(os.path.isfile(os.path.join(self.conf, config)),
                            config)
        self.assertTrue(os.path.isfile(self.path(
            "share", "diverlink", "models", "diver-compact", "model.onnx")))
        self.assertTrue(os.path.isfile(self.path(
            "share", "diverlink", "scenarios", "signer-stop-hover.textproto")))
        self.assertTrue(os.path.isfile(self.path("lib", "sysusers.d",
                                                 "diverlink.conf")))
        self.assertTrue(os.path.isfile(self.path("share", "doc", "diverlink",
                                                 "deploy.md")))

    def test_units_name_the_installed_files(self):
        for name, program, config in (
            ("diverlinkd", "diverlinkd", "diverlinkd.textproto"),
            ("diverlink-pilot", "diverlink-pilot", "pilot.textproto")):
            unit = parse_unit(os.path.join(self.units, name + ".service"))
            argv = command_line(unit, {})
            self.assertEqual(argv[0], self.path("bin", program))
            self.assertIn("--config=" + os.path.join(self.conf, config), argv)
            service = unit["Service"]
            self.assertEqual(service["Restart"], ["on-failure"])
            self.assertEqual(service["StandardError"], ["journal"])
            self.assertEqual(service["User"], ["diverlink"])
            self.assertEqual(unit["Install"]["WantedBy"],
                             ["multi-user.target"])
        pilot = parse_unit(os.path.join(self.units,
                                        "diverlink-pilot.service"))
        self.assertIn("diverlinkd.service", pilot["Unit"]["After"][0].split())
        self.assertIn("diverlinkd.service", pilot["Unit"]["Wants"][0].split())

    def test_systemd_accepts_the_units(self):
        analyze = shutil.which("systemd-analyze")
        if analyze is None:
            self.skipTest("systemd-analyze is not installed")
        units = [os.path.join(self.units, u)
                 for u in ("diverlinkd.service", "diverlink-pilot.service")]
        run = subprocess.run([analyze, "verify"] + units, capture_output=True,
                             text=True, check=False)
        # verify only warns about unknown keys or bad values: any output
        # at all is a mistake in the unit.
        self.assertEqual(run.returncode, 0, run.stderr)
        self.assertEqual(run.stdout + run.stderr, "")

    def test_reinstall_keeps_edited_configs(self):
        config = os.path.join(self.conf, "pilot.textproto")
        with open(config, "a", encoding="utf-8") as f:
            f.write("# edited by the operator\n")
        run = subprocess.run(
            [repo_path("deploy", "install.sh"), self.prefix, SETTINGS["build"]],
            capture_output=True, text=True, check=False)
        self.assertEqual(run.returncode, 0, run.stderr)
        with open(config, encoding="utf-8") as f:
            self.assertTrue(f.read().endswith("# edited by the operator\n"))

    def test_units_run_a_sim_session_with_metrics(self):
        work = os.path.join(self.tmp, "run")
        os.makedirs(work, exist_ok=True)
        video = os.path.join(work, "dive.avi")
        subprocess.run(
            [self.path("bin", "diverlink-synth"), "render",
             "--scenario=" + self.path("share", "diverlink", "scenarios",
                                       "signer-stop-hover.textproto"),
             "--out=" + os.path.join(work, "frames"), "--frames=120",
             "--video=" + video], check=True, capture_output=True)
        port_file = os.path.join(work, "port")
        # What an operator puts in the env files: here, free ports.
        with open(os.path.join(self.conf, "diverlinkd.env"), "w",
                  encoding="utf-8") as f:
            f.write('DIVERLINKD_ARGS="--listen=127.0.0.1:0 '
                    '--metrics_listen=127.0.0.1:0 --port_file=%s"\n' %
                    port_file)
        server_unit = parse_unit(os.path.join(self.units,
                                              "diverlinkd.service"))
        server_log = open(os.path.join(work, "server.log"), "w+",
                          encoding="utf-8")
        server = subprocess.Popen(command_line(server_unit, {}), cwd=work,
                                  stderr=server_log, stdout=server_log)
        pilot = None
        try:
            port = wait_for(lambda: read_if_present(port_file), 30,
                            "the server's port")

            def metrics_address():
                with open(server_log.name, encoding="utf-8") as log:
                    match = re.search(r"metrics on http://(\S+)/metrics",
                                      log.read())
                return match and match.group(1)

            metrics = wait_for(metrics_address, 10, "the metrics line")
            before = scrape(metrics)
            self.assertEqual(
                sample(before, "diverlink_frames_processed_total",
                       'status="ok"'), 0)

            with open(os.path.join(self.conf, "pilot.env"), "w",
                      encoding="utf-8") as f:
                f.write('DIVERLINK_PILOT_ARGS="--server=127.0.0.1:%s '
                        '--camera=file:%s --link=none"\n' % (port, video))
            pilot_unit = parse_unit(
                os.path.join(self.units, "diverlink-pilot.service"))
            pilot = subprocess.Popen(command_line(pilot_unit, {}), cwd=work,
                                     stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)

            def processed():
                page = scrape(metrics)
                value = sample(page, "diverlink_frames_processed_total",
                               'status="ok"')
                return page if value and value >= 10 else None

            first = wait_for(processed, 30, "ten processed frames")
            self.assertEqual(
                sample(first, "diverlink_sessions", 'state="attached"'), 1)
            self.assertEqual(
                sample(first, "diverlink_sessions_opened_total",
                       'resumed="false"'), 1)
            time.sleep(2)
            second = scrape(metrics)
            for name, labels in (
                ("diverlink_frames_received_total", ""),
                ("diverlink_frames_processed_total", 'status="ok"'),
                ("diverlink_stage_duration_seconds_count", 'stage="total"'),
                ("diverlink_stage_duration_seconds_count",
                 'stage="diver_detection"'),
                ("process_cpu_seconds_total", "")):
                self.assertGreater(sample(second, name, labels),
                                   sample(first, name, labels),
                                   "%s{%s} did not move" % (name, labels))
            self.assertGreater(
                sample(second, "diverlink_frames_with_diver_total"), 0)

            # Every metric the dashboard plots is served.
            listed = subprocess.run(
                [sys.executable, repo_path("tests", "deploy",
                                           "static_check_test.py"),
                 "--repo=" + SETTINGS["repo"], "--list_dashboard_metrics"],
                capture_output=True, text=True, check=True).stdout.split()
            self.assertGreater(len(listed), 5)
            served = set(re.findall(r"^# TYPE (\S+) ", second, re.M))
            self.assertEqual(sorted(set(listed) - served), [])

            # systemctl stop: SIGTERM, then a clean exit.
            pilot.send_signal(signal.SIGTERM)
            out, err = pilot.communicate(timeout=30)
            self.assertEqual(pilot.returncode, 0, err)
            self.assertIn("frames", out)
        finally:
            if pilot is not None and pilot.poll() is None:
                pilot.kill()
            server.send_signal(signal.SIGTERM)
            server.wait(timeout=30)
            server_log.close()
        self.assertEqual(server.returncode, 0)
        with open(server_log.name, encoding="utf-8") as log:
            self.assertIn("stopped", log.read())

    def test_runtime_packages_cover_the_image_programs(self):
        """Every library diverlinkd and diverlink-console (the image's
        programs) link comes from a package the runtime stage installs,
        one of their dependencies, or the base image."""
        runtime = subprocess.run(
            [repo_path("deploy", "bootstrap.sh"), "list-runtime"],
            capture_output=True, text=True, check=True).stdout.split()
        provided = set(runtime)
        for package in runtime:
            depends = subprocess.run(
                ["dpkg-query", "-W", "-f=${Depends}", package],
                capture_output=True, text=True, check=False).stdout
            for alternatives in depends.split(","):
                for alternative in alternatives.split("|"):
                    name = alternative.strip().split(" ")[0].split(":")[0]
                    if name:
                        provided.add(name)
        missing = {}
        for program in ("diverlinkd", "diverlink-console"):
            binary = self.path("bin", program)
            needed = re.findall(
                r"NEEDED\s+(\S+)",
                subprocess.run(["objdump", "-p", binary], capture_output=True,
                               text=True, check=True).stdout)
            resolved = dict(re.findall(
                r"^\s*(\S+) => (/\S+)",
                subprocess.run(["ldd", binary], capture_output=True, text=True,
                               check=True).stdout, re.M))
            if any(re.match(r"lib(a|t|ub|l)san\.so", lib) for lib in needed):
                # The image holds a release build; a sanitizer build links
                # its runtime and, without --as-needed, more besides.
                self.skipTest("a sanitizer build, not what the image holds")
            for library in needed:
                package = self.package_of(resolved[library])
                if package not in provided and not self.in_base(package):
                    missing.setdefault(package, []).append(program)
        self.assertEqual(missing, {},
                         "add these to bootstrap.sh's runtime list")

    @staticmethod
    def package_of(path):
        # Debian 12 is usr-merged: dpkg knows a file under one of its names.
        real = os.path.realpath(path)
        for candidate in (path, real, "/usr" + real, real.replace("/usr", "",
                                                                 1)):
            run = subprocess.run(["dpkg", "-S", candidate],
                                 capture_output=True, text=True, check=False)
            if run.returncode == 0:
                return run.stdout.split(":")[0]
        raise AssertionError("no package holds " + path)

    @staticmethod
    def in_base(package):
        priority = subprocess.run(
            ["dpkg-query", "-W", "-f=${Priority}", package],
            capture_output=True, text=True, check=False).stdout
        return priority == "required"


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repo", required=True)
    parser.add_argument("--build", required=True,
                        help="a built build folder to install")
    args, rest = parser.parse_known_args()
    SETTINGS["repo"] = os.path.abspath(args.repo)
    SETTINGS["build"] = os.path.abspath(args.build)
    unittest.main(argv=[sys.argv[0]] + rest)


if __name__ == "__main__":
    main()
