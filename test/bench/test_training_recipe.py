"""The bench times training at the recipe that made each shipped model."""

from edf_ros.bench.core import training_recipe
from edf_ros.model import load_checkpoint
from edf_ros.paths import models_dir


def test_the_bottles_place_is_timed_as_it_was_trained_twice_on_its_own_model():
    train, model_config, recipe = training_recipe("bottle", "place")
    assert recipe == str(models_dir() / "bottle")
    assert train.restarts.count == 2 and train.contact_weight_loss > 0
    assert model_config == load_checkpoint(models_dir() / "bottle" / "place.pt").config


def test_without_a_shipped_model_the_config_sections_are_used(monkeypatch, tmp_path):
    monkeypatch.setattr("edf_ros.paths.models_dir", lambda: tmp_path)
    train, _, recipe = training_recipe("mug", "pick")
    assert recipe == "config/" and train.restarts.count == 1
