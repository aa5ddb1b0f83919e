"""toolkit.models.load reads a ``.pt`` once (issue 16)."""

from __future__ import annotations


def test_models_load_reads_a_grasp_network_pt_once(tmp_path, monkeypatch):
    import torch

    from toolkit.config import to_dict
    from toolkit.models import grasp_network as gn
    from toolkit.models import load
    from toolkit.models.grasp_network.bundle import _save_checkpoint
    from toolkit.models.grasp_network.network import build_model

    cfg = gn.GraspNetworkConfig()
    path = tmp_path / "best.pt"
    _save_checkpoint(path, {"task": gn.TASK, "config": to_dict(cfg),
                               "model_state": build_model(cfg.net).state_dict()})
    calls = []
    real = torch.load

    def counting_load(*args, **kwargs):
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(torch, "load", counting_load)
    predictor = load(path)
    assert predictor.task == "grasp"
    assert len(calls) == 1
