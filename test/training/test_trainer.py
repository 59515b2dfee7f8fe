"""A tiny training run lowers the demo's energy, logs, checkpoints and resumes."""

import dataclasses
import json

import numpy as np
import pytest
import torch

from edf_ros.geometry import PointCloud, random_transform
from edf_ros.model import EDFConfig, EDFModel, load_checkpoint
from edf_ros.model._config import EncoderConfig
from edf_ros.training import NegativeConfig, StageExample, TrainConfig, train_stage


def small_model_config(mode="pick"):
    encoder = EncoderConfig(irreps_hidden="8x0e+4x1o+2x2e", lmax=2, num_layers=1, radial_hidden=16)
    return EDFConfig(
        mode=mode, descriptor_irreps="8x0e+4x1o+2x2e", scene_encoder=encoder,
        grasp_encoder=encoder, num_query_points=2,
    )  # fmt: skip


def synthetic_scene(rng, centre):
    """A grey table with a red block on it; the demo grasps the block from above."""
    table = np.c_[rng.uniform(-0.2, 0.2, (900, 2)), np.zeros(900)]
    block = centre + rng.uniform(-0.02, 0.02, (200, 3)) + [0, 0, 0.02]
    xyz = np.concatenate((table, block))
    rgb = np.concatenate((np.full((900, 3), 0.5), np.tile([0.9, 0.1, 0.1], (200, 1))))
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach axis pointing down
    pose[:3, 3] = centre + [0, 0, 0.03]
    return StageExample(PointCloud(xyz, rgb, "world"), pose)


@pytest.fixture
def examples():
    rng = np.random.default_rng(0)
    return [synthetic_scene(rng, np.array(c)) for c in ([0.05, 0.0, 0.0], [-0.08, 0.06, 0.0])]


def demo_rank(model, example, generator):
    """Fraction of random poses whose energy is below the demo's."""
    with torch.no_grad():
        scene = model.encode_scene(example.scene)
        poses = random_transform(300, (-0.2, -0.2, 0.0), (0.2, 0.2, 0.1), generator)
        demo = torch.as_tensor(example.pose, dtype=torch.float32)[None]
        energies = model.energy(torch.cat((demo, poses)), scene, model.encode_grasp(None))
    return (energies[1:] < energies[0]).float().mean().item()


def mean_demo_rank(model, examples):
    return np.mean([demo_rank(model, e, torch.Generator().manual_seed(1)) for e in examples])


def train_and_check_the_demo_ranks_first(examples, config, out_dir, mcmc_sampler=None):
    """Train a fresh small pick model: after it, fewer than 5% of random poses may score
    below the demo, and fewer than before. Returns the model and the log."""
    torch.manual_seed(0)
    model = EDFModel(small_model_config())
    before = mean_demo_rank(model, examples)
    log = train_stage(model, examples, config, out_dir, "pick", mcmc_sampler, progress=False)
    after = mean_demo_rank(model, examples)
    print("demo rank before", before, "after", after)
    assert after < 0.05 and after < before, (before, after)
    return model, log


@pytest.mark.slow
def test_tiny_training_lowers_demo_energy_and_round_trips(examples, tmp_path):
    config = TrainConfig(
        iterations=40, demos_per_iteration=2, learning_rate=1e-2, checkpoint_every=20,
        negatives=NegativeConfig(num_near=48, num_far=48),
    )  # fmt: skip
    model, log = train_and_check_the_demo_ranks_first(examples, config, tmp_path)
    assert [r["iteration"] for r in log] == list(range(1, 41))
    assert np.mean([r["loss"] for r in log[-10:]]) < np.mean([r["loss"] for r in log[:10]])
    for name in (
        "pick.pt",
        "pick_state.pt",
        "pick_log.jsonl",
        "pick_curve.png",
        "pick_train.yaml",
    ):
        assert (tmp_path / name).exists(), name
    loaded_model = load_checkpoint(tmp_path / "pick.pt")
    for key, value in model.state_dict().items():
        assert torch.equal(loaded_model.state_dict()[key], value), key


@pytest.mark.slow
def test_interrupted_training_resumes_where_it_stopped(examples, tmp_path):
    config = TrainConfig(
        iterations=6, demos_per_iteration=1, checkpoint_every=3,
        negatives=NegativeConfig(num_near=16, num_far=16),
    )  # fmt: skip
    torch.manual_seed(0)
    full = EDFModel(small_model_config())
    train_stage(full, examples, config, tmp_path / "full", "pick", progress=False)

    torch.manual_seed(0)
    first = EDFModel(small_model_config())
    run_dir = tmp_path / "resumed"
    # A kill right after the checkpoint at iteration 3; the in-memory model is then lost.
    _train_until(first, examples, config, run_dir, stop_after=3)
    torch.manual_seed(123)  # a fresh process would start from other random weights
    second = EDFModel(small_model_config())
    log = train_stage(second, examples, config, run_dir, "pick", progress=False)
    assert [r["iteration"] for r in log] == list(range(1, 7))
    for key, value in full.state_dict().items():
        assert torch.allclose(second.state_dict()[key], value, atol=1e-6), key
    lines = (run_dir / "pick_log.jsonl").read_text().splitlines()
    assert [json.loads(line)["iteration"] for line in lines] == list(range(1, 7))


def _train_until(model, examples, config, out_dir, stop_after, mcmc_sampler=None):
    """Run training but raise (like a kill) right after iteration ``stop_after`` is saved."""
    from edf_ros.training import trainer

    original = trainer._StageRun.save

    def save_then_die(self, iteration):
        original(self, iteration)
        if iteration >= stop_after:
            raise KeyboardInterrupt

    trainer._StageRun.save = save_then_die
    try:
        with pytest.raises(KeyboardInterrupt):
            train_stage(model, examples, config, out_dir, "pick", mcmc_sampler, progress=False)
    finally:
        trainer._StageRun.save = original


def fresh_run(examples, out_dir, mode="pick", **config):
    """The log of a fresh small model trained from seed 0 on proposal negatives only."""
    torch.manual_seed(0)
    negatives = NegativeConfig(num_near=16, num_far=16, num_model=0)
    config = TrainConfig(negatives=negatives, **config)
    model = EDFModel(small_model_config(mode))
    return train_stage(model, examples, config, out_dir, mode, progress=False)


def test_training_runs_on_deterministic_kernels_and_restores_the_callers_setting(
    examples, tmp_path, monkeypatch
):
    from edf_ros.training import trainer

    seen = []
    original = trainer._StageRun.run

    def run_and_record(self, progress, label=None):
        seen.append(torch.are_deterministic_algorithms_enabled())
        return original(self, progress, label)

    monkeypatch.setattr(trainer._StageRun, "run", run_and_record)
    assert not torch.are_deterministic_algorithms_enabled()
    fresh_run(examples, tmp_path, iterations=1)
    assert seen == [True]
    assert not torch.are_deterministic_algorithms_enabled()


def test_deterministic_kernels_sum_an_indexing_gradient_alike_on_two_threads():
    """The op that made 2-thread training part: x[idx]'s gradient with repeated indices."""
    from edf_ros.training import deterministic_algorithms

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        generator = torch.Generator().manual_seed(0)
        weights = torch.randn(200_000, 64, generator=generator)
        index = torch.randint(0, 500, (200_000,), generator=generator)
        x = torch.randn(500, 64, generator=generator, requires_grad=True)
        gradients = []
        with deterministic_algorithms():
            for _ in range(4):
                (gradient,) = torch.autograd.grad((x[index] * weights).sum(), x)
                gradients.append(gradient)
    finally:
        torch.set_num_threads(threads)
    assert all(torch.equal(gradients[0], g) for g in gradients[1:])


def test_demo_energy_weight_adds_the_demo_energy_to_the_loss(examples, tmp_path):
    """Same seeds, one step: the first logged loss (taken before any update) grows by
    exactly weight x E(demo)."""
    first = {
        weight: fresh_run(
            examples, tmp_path / str(weight), iterations=1, demos_per_iteration=2,
            demo_energy_weight=weight,
        )[0]
        for weight in (0.0, 0.3)
    }  # fmt: skip
    assert first[0.3]["demo_energy"] == pytest.approx(first[0.0]["demo_energy"], rel=1e-6)
    expected = first[0.0]["loss"] + 0.3 * first[0.0]["demo_energy"]
    assert first[0.3]["loss"] == pytest.approx(expected, rel=1e-5)
    with pytest.raises(ValueError, match="demo_energy_weight"):
        TrainConfig(demo_energy_weight=-1.0)


def place_examples(examples):
    """The pick examples with a grasp cloud: a small grey block 3 cm beyond the fingers."""
    rng = np.random.default_rng(1)
    grasp = PointCloud(rng.uniform(-0.02, 0.02, (150, 3)) + [0, 0, 0.03], np.full((150, 3), 0.3))
    return [dataclasses.replace(e, grasp=grasp) for e in examples]


def test_contact_weight_loss_adds_the_divergence_and_pulls_the_weights_to_the_contact(
    examples, tmp_path
):
    """Same seeds: the first logged loss (before any update) grows by exactly
    weight x KL; trained with it, the query weights move towards the points that touch
    the scene at the demonstration (the KL falls)."""
    logs = {
        weight: fresh_run(
            place_examples(examples)[:1], tmp_path / str(weight), "place", iterations=8,
            learning_rate=0.02, contact_weight_loss=weight,
        )
        for weight in (0.0, 5.0)
    }  # fmt: skip
    plain, contact = logs[0.0], logs[5.0]
    assert "contact_kl" not in plain[0]
    assert contact[0]["contact_kl"] > 0
    assert contact[0]["loss"] == pytest.approx(plain[0]["loss"] + 5.0 * contact[0]["contact_kl"])
    assert contact[-1]["contact_kl"] < 0.5 * contact[0]["contact_kl"]
    with pytest.raises(ValueError, match="contact_weight_loss"):
        TrainConfig(contact_weight_loss=-1.0)


def recorded_sampler_argument(monkeypatch, name):
    """The list that collects keyword ``name`` of every ``sample_poses`` call the trainer
    makes (the calls still run)."""
    from edf_ros.training import trainer

    seen, original = [], trainer.sample_poses

    def recording(*args, **kwargs):
        seen.append(kwargs.get(name))
        return original(*args, **kwargs)

    monkeypatch.setattr(trainer, "sample_poses", recording)
    return seen


def test_model_negatives_can_start_from_the_aligned_pool(examples, tmp_path, monkeypatch):
    """``model_aligned_starts``: the model-sample chains get the model's descriptor-aligned
    poses as candidate starts, as inference does; without it they get none."""
    pools = recorded_sampler_argument(monkeypatch, "start_pool")
    for aligned in (False, True):
        torch.manual_seed(0)
        negatives = NegativeConfig(
            num_near=8, num_far=8, num_model=8, model_aligned_starts=aligned
        )
        config = TrainConfig(iterations=1, demos_per_iteration=1, negatives=negatives)
        log = train_stage(
            EDFModel(small_model_config()), examples, config, tmp_path / str(aligned), "pick",
            progress=False,
        )  # fmt: skip
        assert np.isfinite(log[0]["loss"])
    without, with_pool = pools
    assert without is None
    assert with_pool is not None and with_pool.shape[1:] == (4, 4) and len(with_pool) > 0


def test_place_negatives_start_on_matched_pairs_as_the_sampler_says(
    examples, tmp_path, monkeypatch
):
    """A negative sampler with ``matched_anchors`` starts the place chains with query
    points on the best-matching scene points, as the policy's sampler does; without it
    the chains get no pairs."""
    from edf_ros.policy import load_sampler_config

    pairs = recorded_sampler_argument(monkeypatch, "anchor_pairs")
    for anchors in (0, 16):
        torch.manual_seed(0)
        sampler = dataclasses.replace(
            load_sampler_config("train_negatives"), matched_anchors=anchors, num_chains=8
        )
        config = TrainConfig(
            iterations=1, negatives=NegativeConfig(num_near=8, num_far=8, num_model=8)
        )
        log = train_stage(
            EDFModel(small_model_config("place")), place_examples(examples)[:1], config,
            tmp_path / str(anchors), "place", progress=False, negative_sampler=sampler,
        )  # fmt: skip
        assert np.isfinite(log[0]["loss"])
    without, with_pairs = pairs
    assert without is None
    scene_points, body_points = with_pairs
    assert scene_points.shape == body_points.shape == (16, 3)


@pytest.mark.slow
def test_weight_average_is_what_the_checkpoint_holds_and_resumes(examples, tmp_path, monkeypatch):
    from edf_ros.training import trainer

    decay = 0.5
    config = TrainConfig(
        iterations=4, demos_per_iteration=1, checkpoint_every=2, weight_average_decay=decay,
        negatives=NegativeConfig(num_near=16, num_far=16),
    )  # fmt: skip
    plain = dataclasses.replace(config, weight_average_decay=0.0)
    torch.manual_seed(0)
    model = EDFModel(small_model_config())
    iterates = [{k: v.detach().clone() for k, v in model.named_parameters()}]
    original_step = trainer._StageRun._step

    def step_and_record(self, iteration):  # the plain run's iterate after every step
        record = original_step(self, iteration)
        iterates.append({k: v.detach().clone() for k, v in self.model.named_parameters()})
        return record

    monkeypatch.setattr(trainer._StageRun, "_step", step_and_record)
    train_stage(model, examples, plain, tmp_path / "plain", "pick", progress=False)
    monkeypatch.undo()
    assert len(iterates) == 5
    expected = dict(iterates[0])
    for iterate in iterates[1:]:
        expected = {k: decay * expected[k] + (1 - decay) * iterate[k] for k in expected}

    torch.manual_seed(0)
    first = EDFModel(small_model_config())
    run_dir = tmp_path / "averaged"
    _train_until(first, examples, config, run_dir, stop_after=2)
    torch.manual_seed(123)
    second = EDFModel(small_model_config())
    train_stage(second, examples, config, run_dir, "pick", progress=False)
    loaded = dict(load_checkpoint(run_dir / "pick.pt").named_parameters())
    for key, value in expected.items():
        assert torch.allclose(loaded[key], value, atol=1e-5), key
        assert torch.equal(dict(second.named_parameters())[key], loaded[key]), key
    # the average differs from the last iterate: the checkpoint is not the iterate
    assert any(not torch.allclose(expected[k], iterates[-1][k]) for k in expected)


def test_every_shipped_training_section_loads_and_the_averaged_ones_differ_only_so():
    from pathlib import Path

    import yaml

    from edf_ros.config import load_config
    from edf_ros.policy import load_sampler_config

    path = Path(__file__).parents[2] / "config" / "train.yaml"
    sections = {
        name: load_config(TrainConfig, path, name) for name in yaml.safe_load(path.read_text())
    }
    assert {"pick", "place", "place_plate", "place_average"} <= set(sections)
    assert sections["pick"].weight_average_decay == 0.0
    for averaged, base in (("place_average", "place"), ("place_plate_average", "place_plate")):
        assert sections[averaged].weight_average_decay > 0
        assert dataclasses.replace(sections[averaged], weight_average_decay=0.0) == sections[base]
    # the paper's estimator: the same recipe, only the estimator (and its settings) changed
    assert dataclasses.replace(sections["pick_mcmc"], estimator="contrastive") == sections["pick"]
    place_mcmc = sections["place_mcmc"]
    assert place_mcmc.mcmc_energy_l2 > 0
    plain = dataclasses.replace(place_mcmc, estimator="contrastive", mcmc_energy_l2=0.0)
    assert plain == sections["place"]
    assert sections["pick_pcd"].mcmc_persistent and not sections["pick_mcmc"].mcmc_persistent
    # negatives started as inference starts: only the negatives' sampler and starts changed
    for matched, base in (("place_matched", "place"), ("place_plate_matched", "place_plate")):
        negatives = dataclasses.replace(
            sections[matched].negatives,
            model_sampler="train_negatives",
            model_aligned_starts=False,
        )
        assert dataclasses.replace(sections[matched], negatives=negatives) == sections[base]
        sampler = load_sampler_config(sections[matched].negatives.model_sampler)
        assert sampler.matched_anchors > 0 and sampler.matched_starts


def tiny_chains():
    """A short-run schedule for the MCMC estimator's chains."""
    from edf_ros.sampling import SamplerConfig

    return SamplerConfig(
        num_chains=16, mh_steps=8, langevin_steps=4, refine_steps=0, resample=False
    )


@pytest.mark.slow
def test_mcmc_estimator_lowers_demo_energy(examples, tmp_path):
    """The paper's estimator (negatives from the current model's chains) learns the demo."""
    config = TrainConfig(
        iterations=40, demos_per_iteration=2, learning_rate=1e-2, estimator="mcmc",
        mcmc_energy_l2=0.01,
    )  # fmt: skip
    train_and_check_the_demo_ranks_first(examples, config, tmp_path, tiny_chains())


def test_mcmc_energy_l2_penalises_the_energies_scale(examples, tmp_path):
    """Same seeds, one step: the first loss (before any update) grows by
    l2 x (E(demo)^2 + mean E(negatives)^2), at least l2 x (E(demo)^2 + mean E(negatives)^2)
    by Jensen, the mean being logged."""
    first = {}
    for l2 in (0.0, 0.5):
        torch.manual_seed(0)
        config = TrainConfig(
            iterations=1, demos_per_iteration=1, estimator="mcmc", mcmc_energy_l2=l2
        )
        model = EDFModel(small_model_config())
        first[l2] = train_stage(
            model, examples, config, tmp_path / str(l2), "pick", tiny_chains(), progress=False
        )[0]
    plain, penalised = first[0.0], first[0.5]
    assert penalised["demo_energy"] == pytest.approx(plain["demo_energy"], rel=1e-6)
    assert penalised["negative_energy"] == pytest.approx(plain["negative_energy"], rel=1e-6)
    assert plain["loss"] == pytest.approx(plain["demo_energy"] - plain["negative_energy"])
    jensen = 0.5 * (plain["demo_energy"] ** 2 + plain["negative_energy"] ** 2)
    assert penalised["loss"] - plain["loss"] >= jensen * (1 - 1e-5)
    with pytest.raises(ValueError, match="mcmc_energy_l2"):
        TrainConfig(estimator="mcmc", mcmc_energy_l2=-0.1)
    with pytest.raises(ValueError, match="mcmc_restart_fraction"):
        TrainConfig(mcmc_restart_fraction=1.5)
    with pytest.raises(ValueError, match="estimator 'mcmc' only"):
        TrainConfig(mcmc_persistent=True)  # the contrastive estimator runs no chains


def test_persistent_chains_go_on_from_their_last_step_and_resume(examples, tmp_path, monkeypatch):
    """mcmc_persistent: an example's chains start where its previous step left them (all of
    them with no restarts); they are part of the training state, so a run killed and
    started again continues as if never stopped."""
    from edf_ros.training import trainer

    calls = []
    original = trainer.sample_poses

    def recording(*args, **kwargs):
        result = original(*args, **kwargs)
        calls.append((kwargs.get("initial_poses"), result.chain_poses.clone()))
        return result

    monkeypatch.setattr(trainer, "sample_poses", recording)
    config = TrainConfig(
        iterations=4, demos_per_iteration=2, checkpoint_every=2, estimator="mcmc",
        mcmc_persistent=True, mcmc_restart_fraction=0.0,
    )  # fmt: skip
    torch.manual_seed(0)
    full = EDFModel(small_model_config())
    train_stage(full, examples[:1], config, tmp_path / "full", "pick", tiny_chains(), False)
    assert len(calls) == 4 and calls[0][0] is None
    for (_, previous_end), (start, _) in zip(calls[:-1], calls[1:], strict=True):
        assert torch.equal(start, previous_end)
    monkeypatch.undo()

    torch.manual_seed(0)
    first = EDFModel(small_model_config())
    run_dir = tmp_path / "resumed"
    _train_until(first, examples[:1], config, run_dir, 2, tiny_chains())
    assert "chains" in torch.load(run_dir / "pick_state.pt", weights_only=True)
    torch.manual_seed(123)
    second = EDFModel(small_model_config())
    train_stage(second, examples[:1], config, run_dir, "pick", tiny_chains(), progress=False)
    for key, value in full.state_dict().items():
        assert torch.allclose(second.state_dict()[key], value, atol=1e-6), key
