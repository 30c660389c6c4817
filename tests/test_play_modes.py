"""Players that sample, and Algorithm 1 against the ceiling of imitating them (real Breakout, tiny budgets)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from bc_lightning.data.dataset_builder import ensure_dataset
from bc_lightning.data.protocol import Protocol
from bc_lightning.data.store import DatasetError, policy_path
from bc_lightning.env_rules import EnvRules
from bc_lightning.evaluation.algorithm1 import Condition, ceiling_metrics, evaluate
from bc_lightning.players import PlayerLoadError, load_embedded
from bc_lightning.players.play_mode import PlayMode, draw_actions

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PROTOCOL = Protocol(trajectories=4, conditions=((0, 2), (30, 1), (45, 1)), rules=EnvRules(max_steps=150))


@pytest.fixture(scope="module")
def sampler():
    return load_embedded("Breakout", policy="sample")


def _bytes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}


def test_play_mode_values_are_checked_where_they_are_defined():
    assert PlayMode.from_args("greedy").greedy and PlayMode.from_args(None).tag() == ""
    assert PlayMode.from_args("sample").temperature == 1.0 and PlayMode.from_args("epsilon").epsilon == 0.05
    for args, named in [(("boltzmann",), "player.policy='boltzmann'"), (("sample", 0.0), "player.temperature=0.0"),
                        (("epsilon", None, 1.5), "player.epsilon=1.5"), (("greedy", 0.5), "player.temperature=0.5"),
                        (("sample", None, 0.1), "player.epsilon=0.1")]:
        with pytest.raises(ValueError, match=named.replace("(", r"\(").replace(".", r"\.")):
            PlayMode.from_args(*args)
    with pytest.raises(PlayerLoadError, match="player.temperature=-1"):
        load_embedded("Breakout", policy="sample", temperature=-1)


def test_the_mode_is_part_of_the_identity_and_greedy_keeps_it(sampler):
    greedy = load_embedded("Breakout")
    assert greedy.identity == greedy.policy.sha256[:16] and greedy.name == "embedded-ppo-Breakout"
    assert sampler.name == "embedded-ppo-Breakout-sample-T1" and sampler.identity != greedy.identity
    cooler = load_embedded("Breakout", policy="sample", temperature=0.5)
    eps = load_embedded("Breakout", policy="epsilon", epsilon=0.1)
    assert len({greedy.identity, sampler.identity, cooler.identity, eps.identity}) == 4
    assert "play" not in greedy.record() and sampler.record()["play"] == {"policy": "sample", "temperature": 1.0}
    with pytest.raises(ValueError, match="act_at"):
        sampler.act(np.zeros((1, 4, 84, 84), np.uint8))


def test_draws_depend_on_the_key_alone_and_follow_the_distribution():
    pi = np.tile(np.array([[0.1, 0.0, 0.6, 0.3]], np.float32), (20_000, 1))
    keys = np.stack([np.arange(20_000) // 100, np.arange(20_000) % 100], 1)
    a = draw_actions(pi, keys)
    freq = np.bincount(a, minlength=4) / len(a)
    assert freq[1] == 0.0, "an action of probability 0 is never drawn"
    np.testing.assert_allclose(freq, pi[0], atol=0.015)
    # Row i's draw is its key's: shuffling the batch shuffles the actions with it.
    perm = np.random.default_rng(0).permutation(len(a))
    np.testing.assert_array_equal(draw_actions(pi[perm], keys[perm]), a[perm])
    assert (draw_actions(pi[:3], np.full((3, 2), -1)) == 2).all(), "idle rows get the mode"


def test_sampling_and_epsilon_distributions_are_the_players_own(sampler):
    obs = np.random.default_rng(1).integers(0, 256, (8, 4, 84, 84), dtype=np.uint8)
    keys = np.stack([np.arange(8), np.zeros(8, int)], 1)
    step = sampler.act_policy(obs, keys)
    logits, kind = sampler.policy.scores(obs)
    assert kind == "logits"
    np.testing.assert_allclose(step.policy, torch.softmax(logits.double(), 1).float().numpy(), rtol=1e-6)
    np.testing.assert_allclose(step.network, step.policy, rtol=1e-5), "at T=1 the network's softmax is drawn from"
    greedy = load_embedded("Breakout")
    eps = load_embedded("Breakout", policy="epsilon", epsilon=0.2)
    pe = eps.act_policy(obs, keys).policy
    want = np.full((8, 4), 0.05, np.float32)
    want[np.arange(8), greedy.act(obs)] += 0.8
    np.testing.assert_allclose(pe, want, rtol=1e-6)
    assert greedy.act_policy(obs, keys).policy is None, "a greedy player's fast path computes no distribution"


@pytest.mark.parametrize("mode", [{"policy": "sample"},
                                  pytest.param({"policy": "epsilon", "epsilon": 0.3}, marks=pytest.mark.slow)])
def test_a_sampling_players_dataset_is_the_same_bytes_for_any_envs_and_workers(tmp_path, mode):
    files = {}
    for n_envs, workers in ((1, 0), (8, 0), (3, 2)):
        player = load_embedded("Breakout", **mode)
        reader, _ = ensure_dataset("Breakout", player, PROTOCOL, tmp_path / f"{n_envs}-{workers}", n_envs=n_envs,
                                   workers=workers)
        files[(n_envs, workers)] = _bytes(Path(reader.root))
    first = next(iter(files.values()))
    assert all(f == first for f in files.values())
    assert any(k.endswith(".policy.npy") for k in first)
    manifest = json.loads((Path(reader.root) / "manifest.json").read_text())
    assert manifest["player"]["play"]["policy"] == mode["policy"]
    # What was recorded is what the actions were drawn from: every selected action has mass.
    for i in range(len(reader)):
        pi, sel = reader.action_distribution(i), reader.trajectory(i).labels["selected"]
        assert pi.shape == (len(sel), 4) and (pi[np.arange(len(sel)), sel] > 0).all()
        np.testing.assert_allclose(pi.sum(1), 1.0, atol=2e-3)  # float16 on disk


def test_a_greedy_dataset_keeps_its_files_and_derives_its_one_hot(tiny_dataset):
    reader, _, _ = tiny_dataset
    assert not list(Path(reader.root, "trajectories").glob("*.policy.npy"))
    assert "play" not in reader.manifest["player"] and "policy_sha256" not in reader.records[0]
    sel = reader.trajectory(0).labels["selected"]
    pi = reader.action_distribution(0)
    assert (pi.sum(1) == 1).all() and (pi[np.arange(len(sel)), sel] == 1).all()
    with pytest.raises(DatasetError, match="greedy player") as e:
        reader.network_probs(0)
    assert "\n" not in str(e.value) and "player.policy=sample" in str(e.value)


def test_a_damaged_policy_file_is_named(tmp_path, sampler):
    reader, _ = ensure_dataset("Breakout", sampler, PROTOCOL, tmp_path, n_envs=4)
    p = policy_path(Path(reader.root), 1)
    p.write_bytes(p.read_bytes()[:-8] + b"\0" * 8)
    from bc_lightning.data.store import DatasetReader

    with pytest.raises(DatasetError, match="00001.policy.npy is corrupt"):
        DatasetReader(reader.root)


def test_ceiling_metrics_by_hand():
    # Three steps of a 3-action game; the imitator predicts actions 0, 1, 1 with q below.
    pi = np.array([[0.5, 0.5, 0.0], [0.2, 0.8, 0.0], [1.0, 0.0, 0.0]])
    selected = np.array([1, 1, 0])
    predicted = np.array([0, 1, 1])
    q = np.array([[0.6, 0.3, 0.1], [0.1, 0.8, 0.1], [0.5, 0.25, 0.25]])
    m = ceiling_metrics(pi, selected, predicted, np.log(q))
    assert m["ceiling"] == pytest.approx((0.5 + 0.8 + 1.0) / 3)
    assert m["expected_agreement"] == pytest.approx((0.5 + 0.8 + 0.0) / 3)
    assert m["cross_entropy"] == pytest.approx(-(math.log(0.3) + math.log(0.8) + math.log(0.5)) / 3)
    kl = [0.5 * math.log(0.5 / 0.6) + 0.5 * math.log(0.5 / 0.3),
          0.2 * math.log(0.2 / 0.1) + 0.8 * math.log(0.8 / 0.8),
          1.0 * math.log(1.0 / 0.5)]
    assert m["kl"] == pytest.approx(sum(kl) / 3)
    assert set(ceiling_metrics(pi, selected, predicted, None)) == {"ceiling", "expected_agreement"}


class _Oracle:
    """Predicts argmax π of the very player, with q = π: the best any imitator can do."""

    def __init__(self, player) -> None:
        self.player, self.n_actions = player, player.n_actions

    def observe_keyed(self, obs: np.ndarray, keys: np.ndarray):
        pi = self.player.act_policy(obs, keys).policy.astype(np.float64)
        with np.errstate(divide="ignore"):
            return pi.argmax(1), np.log(pi)


def test_an_oracle_imitator_reaches_the_ceiling_with_zero_kl(sampler):
    cond = Condition("interpolatory", 6, ((0, 1),), 5000, rules=EnvRules(max_steps=200))
    res = {n: evaluate(sampler, {"oracle": _Oracle(sampler)}, "Breakout", cond, n_envs=n)["oracle"] for n in (2, 6)}
    r = res[6]
    assert r["expected_agreement_mean"] == r["ceiling_mean"] < 1.0
    assert r["kl_mean"] == 0.0
    # The realized accuracy scatters around its expectation; accuracy / ceiling is their ratio.
    assert abs(r["mean"] - r["ceiling_mean"]) < 2 * r["se2"] + 0.05
    assert r["accuracy_over_ceiling"] == pytest.approx(r["mean"] / r["ceiling_mean"])
    drop = ("wall_time_s", "steps_per_s")
    assert {k: v for k, v in res[2].items() if k not in drop} == {k: v for k, v in r.items() if k not in drop}


def test_a_greedy_players_ceiling_is_one_and_kl_is_the_cross_entropy(breakout_player):
    from bc_lightning.models import CNNImitator

    torch.manual_seed(0)
    model = CNNImitator(n_actions=4, game="Breakout")
    cond = Condition("interpolatory", 3, ((0, 1),), 5000, rules=EnvRules(max_steps=100))
    r = evaluate(breakout_player, {"cnn": model}, "Breakout", cond, n_envs=3)["cnn"]
    assert r["ceiling_mean"] == 1.0 and r["accuracy_over_ceiling"] == r["mean"]
    assert r["expected_agreement_mean"] == pytest.approx(r["mean"])
    assert r["kl_mean"] == pytest.approx(r["cross_entropy_mean"]) and r["kl_mean"] > 0


@pytest.mark.slow
def test_the_breakout_cards_sampling_figures_replay_exactly():
    """The card's sampling block is what the shipped file plays at player.policy=sample, game for game."""
    from bc_lightning.players.sampling_card import sampling_scores
    from bc_lightning.players.sources import embedded_path

    path = embedded_path("Breakout")
    card = json.loads(path.with_suffix(".json").read_text())
    got = sampling_scores(path, "Breakout", card["eval_episodes"], card["eval_seed"])
    assert got == card["sampling"]


def test_soft_targets_carry_the_recorded_distribution_and_one_hot_rows_give_the_labels_loss(tmp_path, sampler):
    from bc_lightning.data.datamodule import AtariDataModule
    from bc_lightning.models import CNNImitator
    from bc_lightning.models.imitator_module import prediction_target
    from bc_lightning.models.losses import prediction_loss

    protocol = Protocol(trajectories=10, conditions=((0, 3), (30, 1), (45, 1)), rules=EnvRules(max_steps=40))
    reader, _ = ensure_dataset("Breakout", sampler, protocol, tmp_path, n_envs=10)
    dm = AtariDataModule(reader, base_trajectories=10, val_fraction=0.5, batch_size=16, targets="distribution")
    obs, action, dist = next(iter(dm.train_dataloader()))
    assert dist.dtype == torch.float32 and dist.shape == (len(action), 4)
    # Each row is the recorded distribution of that very sample, and its action was drawn from it.
    first = next(iter(dm.train_dataloader().sampler))
    traj, step = dm.train_set.locate(np.asarray(first))
    want = np.stack([reader.action_distribution(int(i))[t] for i, t in zip(traj, step, strict=True)])
    np.testing.assert_array_equal(dist.numpy(), want)
    assert (dist[torch.arange(len(action)), action] > 0).all()
    assert len(dm.val_set[np.arange(3)]) == 2, "the sets themselves keep their pairs for every other reader"
    assert len(next(iter(AtariDataModule(reader, base_trajectories=10, val_fraction=0.5).train_dataloader()))) == 2

    logits = torch.randn(len(action), 4, generator=torch.Generator().manual_seed(0))
    by_hand = -(dist * torch.log_softmax(logits, 1)).sum(1).mean()
    assert prediction_loss(logits, prediction_target((obs, action, dist))).item() == pytest.approx(by_hand.item(), rel=1e-6)
    one_hot = torch.nn.functional.one_hot(action, 4).float()
    assert prediction_loss(logits, one_hot).item() == pytest.approx(prediction_loss(logits, action).item(), rel=1e-6)
    model = CNNImitator(n_actions=4, game="Breakout")
    _, _, parts = model._losses((obs, action, dist))
    assert parts["pred"].item() == pytest.approx(prediction_loss(model(obs), dist).item(), rel=1e-6)
    with pytest.raises(ValueError, match="targets"):
        AtariDataModule(reader, base_trajectories=10, val_fraction=0.5, targets="pi")


def test_soft_targets_are_named_in_the_label():
    from omegaconf import OmegaConf

    from bc_lightning.paper import protocol_deviations

    base = {"data": {"targets": "selected"}, "eval": {}}
    assert not any("targets" in d for d in protocol_deviations(OmegaConf.create(base), evaluation=False))
    soft = OmegaConf.create({"data": {"targets": "distribution"}, "eval": {}})
    assert any("data.targets=distribution" in d for d in protocol_deviations(soft, evaluation=False))
