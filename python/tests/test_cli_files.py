"""Issue #18 defect 6: the command line and its files (configs and data may come from someone
else). Each test failed on main at 56d94b9; docs/validation.md section 13, rows H6a-H6f."""

import errno
import json
import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tg1d
import tg1d.examples
from tg1d import cli, config

CONFIG_LIMIT, DATA_LIMIT = 4 << 20, 64 << 20  # tg1d._files.CONFIG_LIMIT / DATA_LIMIT

EXAMPLE_FILES = ("spec7.toml", "inlet_flux.csv", "outlet_pressure.csv", "observations.csv")

BASE = """
[vessel]
length = 2.0
n_elements = 32
area0 = 0.785
beta = 1.87e5
[inlet]
type = "flux"
t = [0.0, 0.01]
values = [0.0, 1.0]
[outlet]
type = "nonreflecting"
[time]
dt = 1e-5
n_steps = 100
[output]
figures = false
"""

OBS = "t,z,area,flux\n0.0005,1.0,0.785,0.1\n0.0008,1.0,0.785,0.2\n"


def _limit_memory():  # a child that reads /dev/zero on main must not take the machine's memory
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def run_cli(*args, cwd=None, timeout=60):
    exe = Path(sys.executable).parent / "tg1d"
    cmd = [str(exe), *args] if exe.exists() else [sys.executable, "-m", "tg1d", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout,
                          preexec_fn=_limit_memory)


def write(d, text, name="c.toml"):
    p = Path(d) / name
    p.write_text(text)
    return p


def one_clean_line(r):
    """exit status 1 and one line ``tg1d: error: ...`` on stderr, no traceback."""
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("tg1d: error:")]
    assert len(lines) == 1, r.stderr
    return lines[0]


# -- H6a: regular files only, with a size limit --------------------------------------------------


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_a_fifo_as_config_or_data_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "c.toml"
    os.mkfifo(fifo)
    r = run_cli("run", str(fifo), cwd=tmp_path, timeout=30)  # on main: blocked forever
    line = one_clean_line(r)
    assert "FIFO" in line and str(fifo) in line and "regular file" in line
    os.mkfifo(tmp_path / "obs.csv")
    cfg = write(tmp_path, BASE + '[observations]\nfile = "obs.csv"\n', "d.toml")
    with pytest.raises(config.ConfigError, match=r"`observations.file`.*obs.csv is a FIFO"):
        config.load(cfg)
    # an openBF model and the --initial state the same (both opened by the reader on main)
    os.mkfifo(tmp_path / "m.yaml")
    assert "FIFO" in one_clean_line(run_cli("run", "m.yaml", cwd=tmp_path, timeout=30))
    os.mkfifo(tmp_path / "state.npz")
    model = Path(__file__).resolve().parents[2] / "tests" / "data" / "openbf" / "ibif.yaml"
    r = run_cli("run", str(model), "--initial", "state.npz", "--out", "o", cwd=tmp_path, timeout=30)
    assert "`--initial`" in one_clean_line(r) and "FIFO" in r.stderr


def test_dev_zero_and_a_directory_are_refused_before_reading(tmp_path):
    if os.path.exists("/dev/zero"):
        r = run_cli("run", "/dev/zero", cwd=tmp_path, timeout=30)
        line = one_clean_line(r)  # on main: read until out of memory
        assert "/dev/zero is a character device, not a regular file" in line
    d = tmp_path / "conf.toml"
    d.mkdir()
    line = one_clean_line(run_cli("run", str(d), cwd=tmp_path))  # on main: IsADirectoryError traceback
    assert "is a directory, not a regular file" in line
    with pytest.raises(config.ConfigError, match="is a directory"):
        config.load(d)


def test_files_larger_than_the_limit_are_refused_naming_the_file_and_the_limit(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:  # sparse: no disk used
        fh.truncate(CONFIG_LIMIT + 1)
    with pytest.raises(config.ConfigError) as e:
        config.load(big)
    assert str(big) in str(e.value) and "4 MiB" in str(e.value)
    data = tmp_path / "obs.csv"
    with open(data, "wb") as fh:
        fh.write(OBS.encode())
        fh.truncate(DATA_LIMIT + 1)
    with pytest.raises(config.ConfigError) as e:
        config.load(write(tmp_path, BASE + '[observations]\nfile = "obs.csv"\n'))
    assert "`observations.file`" in str(e.value) and str(data) in str(e.value) and "64 MiB" in str(e.value)
    from tg1d import _files

    assert (_files.CONFIG_LIMIT, _files.DATA_LIMIT) == (CONFIG_LIMIT, DATA_LIMIT)


# -- H6b: outputs inside the intended directory, no symlinks, no overwriting without --force ----


@pytest.mark.parametrize("d,what", [("/tmp/elsewhere", "absolute"), ("../up", "climbs out"),
                                    ("a/../../up", "climbs out")])
def test_output_dir_may_not_leave_the_current_directory(tmp_path, d, what):
    cfg = write(tmp_path, BASE.replace("[output]\n", f'[output]\ndir = "{d}"\n'))
    with pytest.raises(config.ConfigError) as e:
        config.load(cfg)
    assert "`output.dir`" in str(e.value) and what in str(e.value) and "--out" in str(e.value)


def test_output_dir_is_relative_to_the_current_directory(tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    conf.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    cfg = write(conf, BASE.replace("[output]\n", '[output]\ndir = "res/one"\n'))
    monkeypatch.chdir(work)
    assert cli.main(["run", str(cfg)]) == 0
    assert (work / "res" / "one" / "summary.json").exists()
    assert not (conf / "res").exists()


def test_symlinks_are_never_written_through(tmp_path, capsys):
    cfg = write(tmp_path, BASE)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").symlink_to(victim)
    for extra in ([], ["--force"]):
        assert cli.main(["run", str(cfg), "--out", str(out), *extra]) == 1
        err = capsys.readouterr().err
        assert "summary.json" in err and "symlink" in err
    assert victim.read_text() == "keep me"  # on main: overwritten with the summary
    # the directory itself a symlink; a symlink on the way from the current directory
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "real", target_is_directory=True)
    (tmp_path / "real").mkdir()
    assert cli.main(["run", str(cfg), "--out", str(link)]) == 1
    assert "symlink" in capsys.readouterr().err and not list((tmp_path / "real").iterdir())
    cfg2 = write(tmp_path, BASE.replace("[output]\n", '[output]\ndir = "link/sub"\n'), "c2.toml")
    r = run_cli("run", str(cfg2), cwd=tmp_path)
    assert "symlink" in one_clean_line(r) and not (tmp_path / "real" / "sub").exists()
    # a dangling symlink as the directory: on main a FileExistsError traceback
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    r = run_cli("run", str(cfg), "--out", str(tmp_path / "dangling"), cwd=tmp_path)
    assert "symlink" in one_clean_line(r) and not (tmp_path / "nowhere").exists()


def test_existing_outputs_are_overwritten_only_with_force(tmp_path, capsys):
    cfg = write(tmp_path, BASE)
    out = tmp_path / "out"
    assert cli.main(["run", str(cfg), "--out", str(out)]) == 0
    before = (out / "summary.json").read_bytes()
    (out / "summary.json").write_text("mine")
    capsys.readouterr()
    assert cli.main(["run", str(cfg), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert str(out / "simulation.npz") in err and "--force" in err
    assert (out / "summary.json").read_text() == "mine"  # refused before any work
    assert cli.main(["run", str(cfg), "--out", str(out), "--force"]) == 0
    assert (out / "summary.json").read_bytes() == before


# -- H6c: a bad data line named by file, line and column, not quoted -----------------------------


def test_a_bad_data_line_is_named_not_quoted(tmp_path):
    secret = "t,z,area,flux\n0.0005,1.0,0.785,0.1\n0.0008,1.0,hunter2-password,0.2\n"
    (tmp_path / "obs.csv").write_text(secret)
    with pytest.raises(config.ConfigError) as e:
        config.load(write(tmp_path, BASE + '[observations]\nfile = "obs.csv"\n'))
    msg = str(e.value)
    assert "hunter2" not in msg and "0.0008" not in msg
    assert f"{tmp_path / 'obs.csv'}:3:3" in msg and "column 3" in msg and "line 3" in msg


# -- H6d: the shipped example run in place writes to the current directory ----------------------


def test_the_shipped_example_in_place_writes_to_the_current_directory(tmp_path):
    src = tg1d.examples.SPEC7.parent
    before = set(os.listdir(src))
    r = run_cli("run", str(tg1d.examples.SPEC7), "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "tg1d-run-out" / "summary.json").exists()
    assert set(os.listdir(src)) == before  # on main: tg1d-run-out/ beside the example
    shutil.rmtree(tmp_path / "tg1d-run-out")


# -- H6e: everything validated before the work starts --------------------------------------------


def test_npz_and_undecodable_data_are_clean_errors(tmp_path):
    np.savez(tmp_path / "obs.npz", t=np.zeros(3), z=np.ones(3))
    with pytest.raises(config.ConfigError, match=r"`observations.file`.*\.npz.*CSV"):
        config.load(write(tmp_path, BASE + '[observations]\nfile = "obs.npz"\n'))
    (tmp_path / "obs.csv").write_bytes(b"t,z,area,flux\n0.0005,1.0,\xff\xfe,0.1\n")
    with pytest.raises(config.ConfigError) as e:  # on main: UnicodeDecodeError
        config.load(write(tmp_path, BASE + '[observations]\nfile = "obs.csv"\n'))
    assert f"{tmp_path / 'obs.csv'}:2:" in str(e.value) and "UTF-8" in str(e.value)
    cfg = tmp_path / "bin.toml"
    cfg.write_bytes(b"[vessel]\nlength = 2.0 # \xff\n")
    line = one_clean_line(run_cli("run", str(cfg), cwd=tmp_path))  # on main: a traceback
    assert f"{cfg}:2:" in line and "UTF-8" in line


def test_the_columns_key_is_refused_not_ignored(tmp_path):
    (tmp_path / "q.csv").write_text("t,a,q\n0,5,0\n0.01,5,1\n")
    text = BASE.replace('t = [0.0, 0.01]\nvalues = [0.0, 1.0]', 'file = "q.csv"\ncolumns = [0, 2]')
    with pytest.raises(config.ConfigError, match=r"`inlet.columns`.*not supported"):
        config.load(write(tmp_path, text))


def test_bounds_inf_below_and_minus_inf_above_are_refused(tmp_path):
    obs = '[observations]\nfile = "obs.csv"\n[estimate]\n[estimate.params]\n'
    (tmp_path / "obs.csv").write_text(OBS)
    with pytest.raises(config.ConfigError, match=r"`estimate.params.beta\[0\]`.*'inf' is no lower bound"):
        config.load(write(tmp_path, BASE + obs + 'beta = ["inf", 2e6]\n'))
    with pytest.raises(config.ConfigError, match=r"`estimate.params.beta\[1\]`.*no upper bound"):
        config.load(write(tmp_path, BASE + obs + 'beta = [1e4, "-inf"]\n'))
    kw = config.load(write(tmp_path, BASE + obs + 'beta = ["-inf", "inf"]\n')).estimate_kwargs()
    assert kw["params"] == {"beta": (None, None)}


def test_the_cli_accepts_what_the_python_api_accepts(tmp_path):
    (tmp_path / "obs.csv").write_text(OBS)
    text = BASE + '[observations]\nfile = "obs.csv"\n[estimate]\ngtol = 0\nftol = 0\nmax_iter = 2\n' \
                  '[estimate.params]\nbeta = [1e4, 2e6]\n'
    kw = config.load(write(tmp_path, text)).estimate_kwargs()
    assert kw["gtol"] == 0 and kw["ftol"] == 0
    tg1d.Windkessel(r1=0.0, c=1e-5, r2=1e4)  # the API's rule
    wk = BASE.replace('[outlet]\ntype = "nonreflecting"', '[outlet]\ntype = "windkessel"\nr1 = 0\nc = 1e-5\nr2 = 1e4')
    p = config.load(write(tmp_path, wk)).build_problem()
    assert p.outlet.r1 == 0
    with pytest.raises(config.ConfigError, match=r"`outlet.r1`.*>= 0"):
        config.load(write(tmp_path, wk.replace("r1 = 0", "r1 = -1")))


def test_simulate_every_is_checked_before_the_fit(tmp_path):
    # 30001 kept states of 20001 nodes: 9.6 GB, over the core's 8 GiB -- on main found by the
    # simulation after the first misfit and the whole fit (here: minutes)
    (tmp_path / "obs.csv").write_text(OBS)
    text = BASE.replace("n_elements = 32", "n_elements = 20000").replace("dt = 1e-5", "dt = 1e-7") \
        .replace("n_steps = 100", "n_steps = 30000").replace("[output]\n", "[output]\nsimulate_every = 1\n") + \
        '[observations]\nfile = "obs.csv"\n[estimate]\n[estimate.params]\nbeta = [1e4, 2e6]\n'
    r = run_cli("run", str(write(tmp_path, text)), "--out", str(tmp_path / "o"), cwd=tmp_path, timeout=60)
    line = one_clean_line(r)
    assert "`output.simulate_every`" in line and "8 GiB" in line
    assert "estimating" not in r.stderr and "J_rel" not in r.stderr and not (tmp_path / "o").exists()


def test_the_demo_checks_its_output_directory_before_the_study(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = run_cli("demo", "--out", str(f), "--no-figures", timeout=30)
    assert "is not a directory" in one_clean_line(r)
    assert "truth" not in r.stderr  # on main: the whole study ran first
    out = tmp_path / "d"
    out.mkdir()
    (out / "table.txt").write_text("mine")
    r = run_cli("demo", "--out", str(out), "--no-figures", timeout=30)
    assert "table.txt" in one_clean_line(r) and "--force" in r.stderr and "truth" not in r.stderr


# -- H6f: one clean line for each OS / Python error ----------------------------------------------


def test_a_name_too_long_and_a_deep_nesting_are_one_clean_line(tmp_path):
    cfg = write(tmp_path, BASE)
    r = run_cli("run", str(cfg), "--out", str(tmp_path / ("x" * 300)), cwd=tmp_path)
    assert "too long" in one_clean_line(r).lower()  # on main: OSError ENAMETOOLONG traceback
    deep = write(tmp_path, "a = " + "[" * 100_000 + "]" * 100_000 + "\n", "deep.toml")
    line = one_clean_line(run_cli("run", str(deep), cwd=tmp_path))  # on main: RecursionError traceback
    assert str(deep) in line and "too deep" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_an_unreadable_config_is_one_clean_line(tmp_path):
    cfg = write(tmp_path, BASE)
    cfg.chmod(0)
    line = one_clean_line(run_cli("run", str(cfg), cwd=tmp_path))
    assert str(cfg) in line and "ermission" in line


@pytest.mark.parametrize("exc,words", [
    (PermissionError(errno.EACCES, "Permission denied", "/x/out"), ["/x/out", "Permission denied"]),
    (FileExistsError(errno.EEXIST, "File exists", "/x/out"), ["/x/out", "File exists"]),
    (OSError(errno.ENAMETOOLONG, "File name too long", "/x/" + "y" * 300), ["File name too long"]),
    (MemoryError(), ["out of memory"]),
    (RecursionError("maximum recursion depth exceeded"), ["nested too deep"]),
    (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"), ["not UTF-8"]),
])
def test_every_failure_is_one_clean_line_and_status_1(monkeypatch, capsys, exc, words):
    def boom(args):
        raise exc

    monkeypatch.setattr(cli, "cmd_run", boom)
    assert cli.main(["run", "x.toml"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("tg1d: error: "), err
    for w in words:
        assert w in err, err
