"""The Dask executor gives the verdict of the local pool, bit for bit, for the same seeds."""
import json

import pytest

from furnace.cli import main

pytest.importorskip("dask.distributed")


def _rows(path):
    d = json.loads(path.read_text())
    return d["results"], [n for n in d["notes"] if "Dask" not in n]


def test_a_local_cluster_of_two_workers_gives_the_local_verdict(tmp_path):
    """Our tracer plans from its samples, not from timings, so the same seeds give the same plan,
    the same batches and the same verdict on either executor. (A renderer that reports images
    only is planned from its measured render cost, which differs from run to run on any executor.)"""
    argv = ["suite", "--scenes", "closed-furnace-0.5", "disk-light-plane", "--no-progress", "--workers", "2"]
    rc_l = main(argv + ["--store", str(tmp_path / "l"), "--json", str(tmp_path / "l.json")])
    rc_d = main(argv + ["--store", str(tmp_path / "d"), "--json", str(tmp_path / "d.json"), "--executor", "dask"])
    assert rc_l == rc_d == 0
    local, dask = _rows(tmp_path / "l.json"), _rows(tmp_path / "d.json")
    assert local == dask                            # every row (statistic, p, bias, CI, status) and every note
    assert len(local[0]) > 20
    assert "batches rendered on Dask (a LocalCluster, 2 workers)" in (tmp_path / "d.json").read_text()


def test_an_api_object_renders_on_the_cluster_and_is_judged(tmp_path):
    import numpy as np

    import furnace
    from harness.dask import DaskExecutor

    class Scaled:                                   # a local class: travels to the workers pickled
        def __init__(self, gain):
            from harness.renderers import make_renderer
            self.gain, self.inner = gain, make_renderer("reference:mis-power")

        def render(self, scene, spp, seed):
            return self.gain * np.asarray(self.inner.render(scene, spp, seed).mean)

    with DaskExecutor(workers=2) as ex:
        ok = furnace.validate(Scaled(1.0), ["closed-furnace-0.5"], store=tmp_path, executor=ex)
        bad = furnace.validate(Scaled(1.03), ["closed-furnace-0.5"], store=tmp_path, executor=ex)
    assert ok.passed and ok.verified, ok.summary()
    assert not bad.passed and any(r.check.name == "image-mean" and r.status == "FAIL" for r in bad.rows)


def test_an_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    rc = main(["suite", "--scenes", "closed-furnace-0.5", "--no-progress", "--store", str(tmp_path), "--executor", "dask",
               "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot reach the Dask scheduler 'tcp://127.0.0.1:9'" in err and "Traceback" not in err
    assert not list((tmp_path).glob("batches/*"))


def test_scheduler_without_dask_executor_is_refused(tmp_path, capsys):
    assert main(["suite", "--scenes", "closed-furnace-0.5", "--store", str(tmp_path), "--scheduler", "tcp://x:1"]) == 2
    assert "--scheduler applies to --executor dask" in capsys.readouterr().err
