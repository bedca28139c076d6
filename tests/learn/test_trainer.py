"""Training on the phantom: the loss falls, Abs Rel beats the untrained net, resume, NaN, DDP."""

import csv
import os
import socket

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from radioguide.errors import ConfigError, DataError, TrainingError
from radioguide.learn.checkpoint import load_checkpoint, load_model
from radioguide.learn.config import TrainConfig, load_train_config
from radioguide.learn.registry import build_method
from radioguide.learn.trainer import train


def _config(tmp_path, method="m3depth", **kw):
    raw = {"method": method, "data": {"kind": "phantom", "frames": 4, "seed": 1},
           "height": 64, "width": 96, "batch_size": 2, "epochs": 100, "lr": 1e-3,
           "out": str(tmp_path / method), "checkpoint_every": 1000, "log_every": 1, **kw}
    return TrainConfig.from_dict(raw)


def _log(path):
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_m3depth_memorises_two_pairs(tmp_path):
    """15 steps on the same two pairs: the loss falls to <= 0.85 x its first value.

    Measured (5 seeds x default / ATEN_CPU_CAPABILITY=default / 1 thread): 0.53-0.72. Whether a
    short run beats the untrained net on held-out pairs is bench/learning_checks.py's.
    """
    cfg = _config(tmp_path, max_steps=15, batch_size=2,
                  data={"kind": "phantom", "frames": 2, "seed": 3, "augment": False})
    result = train(cfg)
    rows = _log(tmp_path / "m3depth" / "log.csv")
    assert [int(r["step"]) for r in rows] == list(range(1, 16))
    assert (tmp_path / "m3depth" / "tensorboard").is_dir()
    total = [float(r["total"]) for r in rows]
    assert np.mean(total[-3:]) < 0.85 * total[0], total
    assert result.steps == 15 and load_checkpoint(result.checkpoint)["step"] == 15


def test_resume_continues_exactly(tmp_path):
    straight = train(_config(tmp_path / "a", max_steps=6, checkpoint_every=3))
    train(_config(tmp_path / "b", max_steps=3, checkpoint_every=3))  # "killed" after step 3
    resumed = train(_config(tmp_path / "b", max_steps=6, checkpoint_every=3), resume=True)
    assert resumed.steps == 6
    a = load_checkpoint(straight.checkpoint)["model"]
    b = load_checkpoint(resumed.checkpoint)["model"]
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-5) for k in a)
    rows = (tmp_path / "b" / "m3depth" / "log.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == [str(i) for i in range(1, 7)]
    with pytest.raises(ConfigError, match="no checkpoint"):
        train(_config(tmp_path / "c", max_steps=1), resume=True)


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    from radioguide.depth import methods

    cfg = _config(tmp_path, max_steps=2, checkpoint_every=2)
    train(cfg)
    before = load_checkpoint(tmp_path / "m3depth" / "last.pt")
    real = methods.M3Depth.loss

    def poisoned(self, batch, generator=None):
        terms = real(self, batch, generator)
        terms.total = terms.total * float("nan")
        return terms

    monkeypatch.setattr(methods.M3Depth, "loss", poisoned)
    with pytest.raises(TrainingError, match="last good checkpoint"):
        train(_config(tmp_path, max_steps=4, checkpoint_every=1), resume=True)
    after = load_checkpoint(tmp_path / "m3depth" / "last.pt")
    assert after["step"] == before["step"] == 2


def test_bad_checkpoints_and_configs(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage")
    with pytest.raises(DataError, match="cannot read"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(DataError, match="not a radioguide depth checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    with pytest.raises(DataError, match="not found"):
        load_model(tmp_path / "none.pt")
    (tmp_path / "cfg.yaml").write_text("method: m3depth\nbatchsize: 4\n")
    with pytest.raises(ConfigError, match="batchsize"):
        load_train_config(tmp_path / "cfg.yaml")
    (tmp_path / "cfg.yaml").write_text("method: m3depth\nheight: 100\n")
    with pytest.raises(ConfigError, match="multiples of 32"):
        load_train_config(tmp_path / "cfg.yaml")
    (tmp_path / "cfg.yaml").write_text("data: {kind: scared}\n")
    with pytest.raises(ConfigError, match="needs a 'path'"):
        load_train_config(tmp_path / "cfg.yaml")
    cfg = load_train_config(tmp_path / "cfg.yaml", **{"data": {"kind": "phantom"}})
    assert (cfg.height, cfg.width, cfg.batch_size, cfg.lr) == (256, 320, 18, 1e-5)  # thesis


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_check(rank, world, port, out, queue):
    try:
        _ddp_train(rank, world, port, out, queue)
    except BaseException:  # report to the parent instead of dying silently
        import traceback

        queue.put((rank, "error", traceback.format_exc()))
        raise


def _ddp_train(rank, world, port, out, queue):
    os.environ.update({"RANK": str(rank), "WORLD_SIZE": str(world), "LOCAL_RANK": str(rank),
                       "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    torch.set_num_threads(1)
    import radioguide.learn.trainer as train_mod

    cfg = TrainConfig.from_dict({"method": "m3depth", "data": {"kind": "phantom", "frames": 8},
                                 "height": 64, "width": 96, "batch_size": 2, "epochs": 5,
                                 "max_steps": 2, "lr": 1e-3, "out": out, "device": "cpu"})
    seen = {}
    original_build = train_mod.build_method

    def build(*a, **k):
        m = original_build(*a, **k)
        seen["model"] = m
        return m

    train_mod.build_method = build
    result = train(cfg)
    # parameters (buffers such as batch-norm statistics sync at the next forward, as in DDP)
    weights = {k: v.detach().clone().numpy() for k, v in seen["model"].named_parameters()}
    queue.put((rank, result.steps, weights))
    from torch import distributed

    distributed.destroy_process_group()


def test_ddp_two_cpu_processes_stay_in_sync(tmp_path):
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    port = _free_port()
    procs = [ctx.Process(target=_ddp_check, args=(r, 2, port, str(tmp_path / "ddp"), queue))
             for r in range(2)]
    for p in procs:
        p.start()
    results = [queue.get(timeout=300) for _ in procs]
    for p in procs:
        p.join(timeout=120)
    errors = [r[2] for r in results if r[1] == "error"]
    assert not errors, errors[0]
    assert all(p.exitcode == 0 for p in procs)
    (r0, steps0, w0), (r1, steps1, w1) = sorted(results, key=lambda r: r[0])
    assert steps0 == steps1 == 2
    import numpy as np

    assert all(np.allclose(w0[k], w1[k], atol=1e-6) for k in w0)
    torch.manual_seed(0)  # the trainer's seed: the same initial weights
    initial = dict(build_method("m3depth").named_parameters())
    moved = [k for k in w0 if not np.allclose(w0[k], initial[k].detach().numpy())]
    assert moved, "training changed no weight"
    assert (tmp_path / "ddp" / "last.pt").is_file()
