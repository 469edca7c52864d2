import json
import subprocess

import pytest

from curiosity_mapper.cli.base import cli_argv

pytestmark = pytest.mark.integration  # every test here starts processes


def cli(*args, check=True):
    proc = subprocess.run(
        cli_argv(*args),
        capture_output=True,
        text=True,
        timeout=300,
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def last_json(proc):
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_bench_env_json_has_the_contract_keys():
    out = last_json(cli("bench", "env", "--json", "--steps", "2000"))
    assert {"steps_per_s", "steps_per_s_mapping", "beams"} <= set(out)
    assert out["beams"] == 80 and out["steps_per_s"] > 0 and out["steps_per_s_mapping"] > 0


def test_demo_writes_a_picture(tmp_path):
    out = last_json(cli("demo", "--json", "--out", str(tmp_path), "--max-actions", "40"))
    assert out["actions"] <= 40 and 0 < out["completeness"] <= 1
    assert (tmp_path / "demo_env1.png").is_file()


def test_worlds_list_and_show(tmp_path):
    listing = last_json(cli("worlds", "list", "--json"))
    assert [w["name"] for w in listing["worlds"]] == [
        "env1",
        "env2",
        "env3",
        "aws-small-house",
        "aws-bookstore",
    ]
    cli("worlds", "show", "env2", "--out", str(tmp_path / "env2.png"))
    assert (tmp_path / "env2.png").is_file()
    cli("worlds", "generate", "--seed", "4", "--count", "2", "--out", str(tmp_path))
    assert (tmp_path / "procedural_5.yaml").is_file()
    assert cli("demo", "--world", str(tmp_path / "procedural_5.yaml"), "--max-actions", "5")


def test_bad_input_gets_a_clear_error():
    proc = cli("demo", "--world", "nowhere.yaml", check=False)
    assert proc.returncode == 2 and "not found" in proc.stderr
    proc = cli("demo", "--reward", "bogus", check=False)
    assert proc.returncode == 2 and "invalid choice" in proc.stderr
    proc = cli("bench", "env", "--steps", "0", check=False)
    assert proc.returncode != 0 and "--steps" in proc.stderr


def test_bench_transport_and_learner_json():
    out = last_json(cli("bench", "transport", "--json", "--transitions", "5000", "--durable"))
    keys = {"transitions_per_s", "sent", "received", "lost", "durable_transitions_per_s"}
    assert keys <= set(out)
    assert out["sent"] == out["received"] == 5000 and out["lost"] == out["durable_lost"] == 0
    assert out["durable_log_syncs"] > 0  # its acks waited for the log
    out = last_json(cli("bench", "learner", "--json", "--updates", "5", "--rounds", "1"))
    assert {"updates_per_s", "baseline_updates_per_s", "ratio"} <= set(out)
    assert out["updates_per_s"] > 0 and out["ratio"] > 0


def test_train_needs_a_budget_and_local(tmp_path):
    proc = cli("train", "--local", check=False)
    assert proc.returncode == 2 and "--episodes" in proc.stderr
    proc = cli("train", "--episodes", "3", check=False)
    assert proc.returncode == 2 and "--local" in proc.stderr
    proc = cli(
        "train",
        "--local",
        "--episodes",
        "3",
        "--out",
        str(tmp_path),
        "--set=noise.kind=gauss",
        check=False,
    )
    assert proc.returncode == 2 and "noise.kind: invalid choice 'gauss'" in proc.stderr
    assert not (tmp_path / "logs" / "actor0.log").exists()  # refused before any role started


def test_a_launcher_checks_every_role_before_starting_any(tmp_path):
    out = tmp_path / "run"
    for mode in ("--local", "--serial"):
        proc = cli(
            "train", mode, "--world", "nowhere", "--episodes", "2", "--out", str(out), check=False
        )
        assert proc.returncode == 2 and "unknown world 'nowhere'" in proc.stderr
        assert "Traceback" not in proc.stderr and not out.exists()  # nothing was started
    proc = cli(
        "train",
        "--local",
        "--episodes",
        "2",
        "--out",
        str(out),
        "--set=actor.env.reward=boredom",
        check=False,
    )
    assert proc.returncode == 2 and "reward: invalid choice 'boredom'" in proc.stderr
    assert not out.exists()
    proc = cli("train", "--local", "--out", str(out), check=False)
    assert proc.returncode == 2 and "exactly one of --episodes N or --steps N" in proc.stderr


def test_user_errors_get_a_message_and_no_traceback(tmp_path):
    cases = [
        (["evaluate", "--policy", str(tmp_path / "missing.pt"), "--world", "env1"], "no such file"),
        (
            ["probe", "--checkpoint", "results/policies/curiosity_env1.pt"],
            "not a training checkpoint",
        ),
        (["monitor", "--namespace", "a/*", "--once"], "bad namespace"),
        (["reproduce", "--variants", "boredom", "--no-train", "--out", str(tmp_path)], "boredom"),
        (["compare", "--policies", "random", "--worlds", "flat:5", "--workers", "-3"], "--workers"),
        (["ros2", "sim", "--world", "env9"], "unknown world"),  # before it looks for a router
        (
            ["serve", "--checkpoint", "results/policies/curiosity_env1.pt", "--http-port", "70000"],
            "a port is 0-65535",
        ),
    ]
    for argv, says in cases:
        proc = cli(*argv, check=False)
        assert proc.returncode == 2, (argv, proc.stderr)
        assert says in proc.stderr and "Traceback" not in proc.stderr, (argv, proc.stderr)
    # a run that cannot start: exit 1, a message, no traceback
    proc = cli("router", "--listen", "tcp/127.0.0.1:99999", check=False)
    assert proc.returncode == 1 and "cannot listen on tcp/127.0.0.1:99999" in proc.stderr
    assert "Traceback" not in proc.stderr and ".rs:" not in proc.stderr, proc.stderr


def test_a_command_builds_only_its_own_flags_and_imports():
    """``monitor`` and ``router`` start without torch or numba (the other
    commands' configs import them); ``actor`` still gets its whole parser."""
    probe = (
        "import sys\n"
        "from curiosity_mapper.cli import main\n"
        "try:\n"
        "    main(sys.argv[1:])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(sorted(m for m in ('torch', 'numba') if m in sys.modules))\n"
    )

    def heavy(*args):
        proc = subprocess.run(
            [cli_argv()[0], "-c", probe, *args], capture_output=True, text=True, timeout=120
        )
        return proc.stdout.strip().splitlines()[-1], proc.stdout

    for light in (["monitor", "--help"], ["router", "--help"], ["worlds", "list"], ["--help"]):
        assert heavy(*light)[0] == "[]", light
    loaded, text = heavy("actor", "--help")
    assert loaded == "['numba', 'torch']" and "--max-actions" in text and "--id" in text
    # a bad flag of a lazily built command is still an argparse error naming it
    bad = cli("monitor", "--no-such-flag", check=False)
    assert bad.returncode == 2 and "--no-such-flag" in bad.stderr
