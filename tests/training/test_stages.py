"""Each stage's YAML decides what trains: frozen parameters stay bit-identical and get no optimizer state."""

import fnmatch

import pytest
import torch
import yaml
from conftest import CONFIGS, fast

from vlga.cli import build_cli
from vlga.training.stage import Stage

STAGES = {"geometry_stage": {}, "joint_stage": {"--model.init_from": "null"}, "baseline_stage": {}}


def freezing_patterns(stage: str) -> tuple[list[str], list[str]]:
    cfg = yaml.safe_load(open(f"configs/{stage}.yaml"))
    stage = cfg["model"]["stage"]
    return stage["trainable"], stage.get("frozen", [])


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_trains_exactly_what_its_yaml_says(workdir, stage):
    extra = [a for kv in STAGES[stage].items() for a in kv]
    cli = build_cli(["--config", f"configs/{stage}.yaml", *fast("--trainer.limit_train_batches", "2", *extra)],
                    run=False)
    module = cli.model
    before = {n: p.detach().clone() for n, p in module.policy.experts.named_parameters()}
    buffers = {n: b.clone() for n, b in module.policy.experts.named_buffers()}
    cli.trainer.fit(module, cli.datamodule)

    patterns, frozen = freezing_patterns(stage)
    fixed = tuple(f"{n}.{part}." for n, e in module.policy.experts.items() for part in e.frozen_parts)
    should_train = {n for n in before if any(fnmatch.fnmatchcase(n, p) for p in patterns)
                    and not any(fnmatch.fnmatchcase(n, p) for p in frozen) and not n.startswith(fixed)}
    after = dict(module.policy.experts.named_parameters())
    for name, old in before.items():
        if name not in should_train:
            assert torch.equal(after[name], old), f"{stage}: frozen {name} changed"
            assert not after[name].requires_grad
    # A frozen expert runs as at inference: no dropout, and its norms' running statistics do not move.
    for expert, module_ in module.policy.experts.items():
        if not any(n.startswith(f"{expert}.") for n in should_train):
            moved = [n for n, b in module_.named_buffers(prefix=expert) if not torch.equal(b, buffers[n])]
            assert not moved and not module_.training, f"{stage}: frozen {expert} trained its buffers {moved[:3]}"
    # Every trainable parameter must receive a gradient (DDP stalls on a trainable parameter without one).
    unchanged = sorted(n for n in should_train if torch.equal(after[n], before[n]))
    assert not unchanged, f"{stage}: trainable but never updated: {unchanged[:5]} ({len(unchanged)} in all)"

    opt = cli.trainer.optimizers[0]
    in_optimizer = {id(p) for g in opt.param_groups for p in g["params"]}
    with_state = {id(p) for p in opt.state}
    trainable_ids = {id(after[n]) for n in should_train}
    assert in_optimizer == trainable_ids and with_state <= trainable_ids


def test_unmatched_freezing_pattern_is_named(workdir):
    cli = build_cli(["--config", "configs/geometry_stage.yaml", *fast()], run=False)
    with pytest.raises(ValueError, match="pattern 'geometery.\\*' matches no parameter"):
        Stage({"geometry.pointmap": 1.0}, ["geometery.*"]).apply(cli.model.policy)


def test_frozen_exceptions_stay_frozen_and_an_unmatched_one_is_named(workdir):
    cli = build_cli(["--config", "configs/geometry_stage.yaml", *fast()], run=False)
    policy = cli.model.policy
    Stage({"geometry.pointmap": 1.0}, ["geometry.*"], ["geometry.pointmap_decoder.*"]).apply(policy)
    params = dict(policy.experts.named_parameters())
    decoder = [p for n, p in params.items() if n.startswith("geometry.pointmap_decoder.")]
    assert decoder and not any(p.requires_grad for p in decoder)
    assert all(p.requires_grad for n, p in params.items() if n.startswith("geometry.layers."))
    with pytest.raises(ValueError, match="model.stage.frozen: pattern 'geometry.nothing.\\*' matches no parameter"):
        Stage({"geometry.pointmap": 1.0}, ["geometry.*"], ["geometry.nothing.*"]).apply(policy)


def test_joint_stage_starts_from_the_geometry_stage_output(workdir):
    from vlga.cli import main

    assert main(["fit", "--config", "configs/geometry_stage.yaml", *fast()]) == 0
    ckpt = next(workdir.glob("runs/geometry_stage/version_0/checkpoints/last.ckpt"))
    ema = torch.load(ckpt, map_location="cpu", weights_only=True)["vlga_ema"]
    cli = build_cli(["--config", "configs/joint_stage.yaml", *fast()], run=False)
    params = dict(cli.model.policy.experts.named_parameters())
    assert not all(torch.equal(params[k], v) for k, v in ema.items())  # a fresh model differs
    cli.model.trainer = cli.trainer
    cli.model.setup("fit")  # init_from is applied when a new fit starts
    for name, value in ema.items():  # the geometry stage's EMA weights, decoder included
        assert torch.equal(params[name], value), name
    assert any(k.startswith("geometry.pointmap_decoder.") for k in ema)


@pytest.fixture(scope="module")
def tiny_policy():
    from vlga.policy import VLGAPolicy, load_policy_config

    return VLGAPolicy(load_policy_config(CONFIGS / "model/tiny.yaml"))


@pytest.mark.parametrize("weights, trainable, message", [
    # A trainable expert no active loss reaches would get no gradient: DDP waits for it forever.
    ({"geometry.pointmap": 1.0}, ["geometry.*", "action.*"],
     r"model.stage.trainable: 'action.\*' trains expert 'action', which no active loss reaches"),
    # An active loss whose expert is frozen trains nothing it is meant to.
    ({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["action.*"],
     r"model.stage: loss 'geometry.pointmap' is active but its expert trains nothing"),
    ({"geometry.pointmp": 1.0}, ["geometry.*"], r"model.stage.loss_weights: unknown loss 'geometry.pointmp'"),
    ({"geometry.pointmap": 0.0}, ["geometry.*"], r"model.stage.loss_weights: no loss has a non-zero weight"),
])
def test_inconsistent_stage_is_refused_in_one_line(tiny_policy, weights, trainable, message):
    with pytest.raises(ValueError, match=message) as err:
        Stage(weights, trainable).apply(tiny_policy)
    assert "\n" not in str(err.value)


def test_upstream_experts_may_train_on_a_downstream_loss(tiny_policy):
    """The Tab. 5 ablation without L_pmap: G trains through A's flow loss alone (A sees G)."""
    Stage({"action.flow": 1.0, "geometry.pointmap": 0.0}, ["geometry.*", "action.*"]).apply(tiny_policy)
    assert tiny_policy.experts["geometry"].projector[0].weight.requires_grad
    assert not tiny_policy.experts["geometry"].backbone.patch_embed.cls_token.requires_grad  # a frozen part


def test_cli_refuses_an_inconsistent_stage_before_training(workdir, capsys):
    from vlga.cli import main

    code = main(["fit", "--config", "configs/geometry_stage.yaml", "--model.stage.trainable",
                 '["geometry.*", "action.*"]', *fast()])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no active loss reaches" in err[0]
    assert not list(workdir.glob("runs/*/version_*/checkpoints"))


@pytest.fixture(scope="module")
def demo_batch(tiny_policy):
    from vlga.data.datamodule import NuScenesDataModule

    dm = NuScenesDataModule(batch_size=1)
    dm.processor = tiny_policy.processor()
    dm.prepare_data()
    dm.setup("fit")
    return dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)


def backward(policy, stage, batch) -> None:
    policy.zero_grad(set_to_none=True)
    stage.apply(policy)
    policy.train()
    policy(batch, stage.active)[0].backward()


def test_a_trainable_parameter_no_active_loss_reaches_is_named_after_the_first_backward(tiny_policy, demo_batch):
    """Tab. 5's G without L_pmap: A reads G's keys and values, never its read-out, so G's last layer past
    attention, its final norm and its pointmap decoder get no gradient (DDP stops on them)."""
    stage = Stage({"action.flow": 1.0, "geometry.pointmap": 0.0}, ["geometry.*", "action.*"])
    backward(tiny_policy, stage, demo_batch)
    with pytest.raises(ValueError, match=r"model.stage: 36 trainable parameters got no gradient from the active "
                                         r"losses \(action.flow\) on the first batch: "
                                         r"'geometry.layers.1.self_attn.o_proj.weight'") as err:
        stage.check_reached(tiny_policy)
    assert "\n" not in str(err.value)
    # The independent count: every parameter of those parts.
    geometry = tiny_policy.experts["geometry"]
    parts = [geometry.layers[1].self_attn.o_proj, geometry.layers[1].post_attention_layernorm,
             geometry.layers[1].mlp, geometry.norm, geometry.pointmap_decoder]
    assert sum(len(list(p.parameters())) for p in parts) == 36


def test_frozen_readouts_freeze_exactly_what_only_the_read_out_reaches(tiny_policy, demo_batch):
    stage = Stage({"action.flow": 1.0, "geometry.pointmap": 0.0}, ["geometry.*", "action.*"],
                  frozen_readouts=["geometry"])
    backward(tiny_policy, stage, demo_batch)
    stage.check_reached(tiny_policy)  # every trainable parameter got a gradient
    params = dict(tiny_policy.experts.named_parameters())
    assert not params["geometry.layers.1.mlp.up_proj.weight"].requires_grad
    assert not params["geometry.norm.weight"].requires_grad
    assert params["geometry.layers.1.self_attn.k_proj.weight"].requires_grad  # A reads the last layer's K/V
    assert params["geometry.layers.0.mlp.up_proj.weight"].requires_grad
    assert params["geometry.layers.0.mlp.up_proj.weight"].grad.abs().sum() > 0


@pytest.mark.parametrize("readouts, message", [
    (["geometery"], r"model.stage.frozen_readouts: unknown expert 'geometery'"),
    (["geometry"], r"model.stage.frozen_readouts: 'geometry' has an active loss of its own \('geometry.pointmap'\)"),
])
def test_a_bad_frozen_readouts_entry_is_refused_in_one_line(tiny_policy, readouts, message):
    with pytest.raises(ValueError, match=message):
        Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"],
              frozen_readouts=readouts).apply(tiny_policy)
