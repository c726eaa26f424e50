"""Config: defaults, overrides from dicts and CLI strings, clear errors naming the key."""

from __future__ import annotations

import dataclasses

import pytest

from models import config as config_module
from models.config import (
    LEGACY,
    PUBLIC_CODE,
    WORK_MAX,
    ConfigError,
    MQFConfig,
    config_bounds,
    config_help,
    config_schema,
    estimated_work,
    parse_set_args,
)


def test_defaults_match_spec():
    c = MQFConfig()
    assert (c.basis, c.order, c.hidden_layers, c.activation) == ("polynomial", 2, 3, "tanh")
    assert (c.lr, c.gamma, c.n_action_samples) == (1e-3, 0.99, 1000)
    assert (c.mixer, c.loss, c.conservative_alpha) == ("vdn", "squared", 0.0)
    assert (c.eval_interval, c.converge_window, c.converge_tolerance) == (500, 5, 1.0)
    # new models: clinical reward, fitted Q evaluation, a step budget that meets the 60 s target;
    # the legacy preset restores the earlier reward, estimator and 20,000-step cap
    assert (c.reward, c.estimator, c.max_steps) == ("clinical", "fqe", 3000)
    legacy = MQFConfig.legacy()
    assert (legacy.reward, legacy.estimator, legacy.max_steps) == ("paper", "legacy", 20000)
    assert legacy.replicates >= 5  # the legacy confidence needs at least 5 (docs/design/mqf.md)
    for key in ("estimator", "fqe_start"):
        with pytest.raises(ConfigError, match=key):
            MQFConfig.from_overrides({key: "nope"})
    assert c.reward_c == 10.0 and c.coefficient_scaling
    assert (c.replicates, c.fqe_replicates, MQFConfig.legacy().replicates) == (2, 5, 5)
    assert c.n_basis == 3
    assert MQFConfig(basis="fourier", order=3, max_method="sampled").n_basis == 7


def test_shipped_defaults_and_public_code_preset():
    c = MQFConfig()
    assert (c.hidden_width, c.batch_size, c.tau, c.max_method, c.eval_weights) == (
        64,
        256,
        0.02,
        "exact",
        "target",
    )
    p = MQFConfig.public_code()
    assert (p.hidden_width, p.batch_size, p.tau, p.max_method, p.eval_weights, p.loss) == (
        256,
        512,
        0.005,
        "sampled",
        "online",
        "huber",
    )
    # the preset names exactly the settings that differ, and every one is documented
    differ = {
        f.name for f in dataclasses.fields(MQFConfig) if getattr(c, f.name) != getattr(p, f.name)
    }
    assert differ == set(PUBLIC_CODE)
    docs = config_help()
    assert all("public code" in docs[k] for k in PUBLIC_CODE)
    assert all(f"``{k}" in config_module.__doc__ for k in PUBLIC_CODE)
    # docs/design/mqf.md, "Defaults" (the public code's MQF runs, with the paper's squared loss)
    spec = MQFConfig.from_overrides({**PUBLIC_CODE, "loss": "squared"})
    assert (
        spec.hidden_layers,
        spec.hidden_width,
        spec.lr,
        spec.batch_size,
        spec.tau,
        spec.gamma,
    ) == (
        3,
        256,
        1e-3,
        512,
        0.005,
        0.99,
    )
    assert MQFConfig.public_code({"gamma": 0.5}).gamma == 0.5
    with pytest.raises(ConfigError) as e:
        MQFConfig.public_code({"nope": 1})
    assert e.value.key == "nope"


def test_fourier_needs_a_non_exact_max():
    with pytest.raises(ConfigError, match="sampled") as e:
        MQFConfig.from_overrides({"basis": "fourier"})
    assert e.value.key == "max_method"
    assert MQFConfig.from_overrides({"basis": "fourier", "max_method": "in_support"}).n_basis == 5


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        MQFConfig().gamma = 0.5  # type: ignore[misc]


def test_overrides_and_string_coercion():
    c = MQFConfig.from_overrides(
        parse_set_args(
            [
                "gamma=0.9",
                "hidden_width=64",
                "mixer=qmix",
                "coefficient_scaling=false",
                "max_steps=1_000",
            ]
        )
    )
    assert c.gamma == 0.9 and c.hidden_width == 64 and c.mixer == "qmix"
    assert c.coefficient_scaling is False and c.max_steps == 1000
    assert MQFConfig.from_overrides({"batch_size": "256.0"}).batch_size == 256


@pytest.mark.parametrize(
    "overrides,key",
    [
        ({"gamma": 0}, None),
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": "abc"}, "gamma"),
        ({"lr": -1}, "lr"),
        ({"batch_size": 0}, "batch_size"),
        ({"hidden_width": 1.5}, "hidden_width"),
        ({"nope": 1}, "nope"),
        ({"basis": "chebyshev"}, "basis"),
        ({"basis": "fourier", "max_method": "exact"}, "max_method"),
        ({"replicates": 0}, "replicates"),
        ({"coefficient_scaling": "maybe"}, "coefficient_scaling"),
        ({"eval_weights": "ema"}, "eval_weights"),
    ],
)
def test_errors_name_the_key(overrides, key):
    if key is None:  # gamma = 0 is allowed (the learning test uses it)
        assert MQFConfig.from_overrides(overrides).gamma == 0.0
        return
    with pytest.raises(ConfigError) as ei:
        MQFConfig.from_overrides(overrides)
    assert ei.value.key == key
    assert str(ei.value).startswith(key)


def test_roundtrip_dict_and_docs():
    c = MQFConfig.from_overrides({"order": 4, "basis": "legendre"})
    assert MQFConfig.from_dict(c.to_dict()) == c
    docs = config_help()
    assert list(docs) == [f.name for f in dataclasses.fields(MQFConfig)]
    assert all(docs.values())
    schema = config_schema()["properties"]
    assert list(schema) == list(docs)
    assert schema["gamma"] == {
        "type": "number",
        "default": 0.99,
        "description": docs["gamma"],
        "minimum": 0.0,
        "exclusiveMaximum": 1.0,
    }
    assert schema["hidden_width"]["type"] == "integer" and schema["basis"]["type"] == "string"
    assert schema["deterministic"]["type"] == "boolean"
    # every default in the schema is the config's own default
    assert MQFConfig.from_overrides({k: v["default"] for k, v in schema.items()}) == MQFConfig()


# --- the training limits (ADR 0017) -----------------------------------------------------------

#: What a security probe got a 202 for: each far past what the 2-core machine can train.
PROBE = {
    "max_steps": 10_000_000,
    "hidden_width": 4096,
    "hidden_layers": 8,
    "replicates": 64,
    "batch_size": 1_000_000,
    "torch_threads": 256,
}


def test_every_number_has_bounds_and_the_schema_states_them():
    schema = config_schema()["properties"]
    for f in dataclasses.fields(MQFConfig):
        if schema[f.name]["type"] not in ("integer", "number"):
            continue
        prop = schema[f.name]
        assert "minimum" in prop or "exclusiveMinimum" in prop, f.name
        assert config_bounds()[f.name], f.name
        if "cap" in f.metadata:
            assert prop["maximum"] == f.metadata["cap"]
    # what the probe set is capped, each cap in the schema
    assert {k: schema[k]["maximum"] for k in PROBE} == {
        "max_steps": 40_000,
        "hidden_width": 512,
        "hidden_layers": 6,
        "replicates": 10,
        "batch_size": 1024,
        "torch_threads": 2,
    }


@pytest.mark.parametrize("key", sorted(PROBE))
def test_a_value_past_its_cap_names_the_setting_and_the_cap(key):
    cap = config_schema()["properties"][key]["maximum"]
    with pytest.raises(ConfigError) as e:
        MQFConfig.from_overrides({key: PROBE[key]})
    assert e.value.key == key
    assert f"at most {cap:,}" in str(e.value) and str(PROBE[key]) in str(e.value)
    # the cap itself is allowed (in a short run: the work is bounded too)
    assert MQFConfig.from_overrides({"max_steps": 100, key: cap}).to_dict()[key] == cap


def test_a_value_below_its_minimum_names_the_setting():
    for key, bad, words in (
        ("eval_interval", 1, "[10, 40,000]"),
        ("grid_step", 0.01, "[0.5, 100]"),
        ("lr", 0.0, "(0, 1]"),
        ("seed", -1, "[0, 2^63)"),
    ):
        with pytest.raises(
            ConfigError, match=rf"^{key}: must be .*{__import__('re').escape(words)}"
        ):
            MQFConfig.from_overrides({key: bad})


def test_the_work_of_a_whole_run_is_bounded_too():
    # every setting under its cap, together hours of training: refused, naming max_steps
    big = {"hidden_width": 512, "hidden_layers": 6, "batch_size": 1024, "max_steps": 3000}
    cfg = MQFConfig.from_overrides(big, limits=False)
    assert estimated_work(cfg) > WORK_MAX
    with pytest.raises(ConfigError) as e:
        MQFConfig.from_overrides(big)
    assert e.value.key == "max_steps" and f"{WORK_MAX:.3g}" in str(e.value)
    most = int(str(e.value).split("max_steps may be at most ")[1].split(",")[0].replace(" ", ""))
    assert estimated_work(MQFConfig.from_overrides({**big, "max_steps": most})) <= WORK_MAX
    # the shipped defaults, the public code's settings and the legacy product fit
    for c in (MQFConfig(), MQFConfig.public_code(), MQFConfig.legacy()):
        assert estimated_work(c) <= WORK_MAX
    assert (
        estimated_work(MQFConfig.from_overrides({**LEGACY, **PUBLIC_CODE}, limits=False)) > WORK_MAX
    )


def test_a_stored_config_past_todays_caps_still_loads():
    # models trained before the caps (or on a bigger worker) keep loading: from_dict skips them
    stored = {**MQFConfig().to_dict(), "torch_threads": 8, "max_steps": 100_000}
    assert MQFConfig.from_dict(stored).torch_threads == 8
    with pytest.raises(ConfigError):
        MQFConfig.from_overrides(stored)
    with pytest.raises(ConfigError):  # but what makes no sense never loads
        MQFConfig.from_dict({**stored, "gamma": 1.5})
