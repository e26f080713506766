"""Prompt sets: validation, the embedding cache, and the atomic swap under concurrent readers."""

from __future__ import annotations

import math
import sys
import threading

import numpy as np
import pytest

from semnav.perception.prompts import EmbeddingCache, PromptBank, PromptError, class_errors, template_errors


class CountingEmbed:
    """A text encoder stand-in: one row per prompt, derived from the prompt text; counts calls."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, ...]] = []

    def __call__(self, prompts: tuple[str, ...]) -> np.ndarray:
        self.calls.append(prompts)
        return np.array([[float(len(p)), float(sum(map(ord, p)))] for p in prompts])


def test_prompts_follow_the_template() -> None:
    bank = PromptBank([("grass", 2.0), ("sky", 4.0)])
    ps = bank.current
    assert ps.prompts == ("a photo of a grass", "a photo of a sky")
    assert ps.cost_array.tolist() == [2.0, 4.0]
    with pytest.raises(ValueError):
        ps.cost_array[0] = 1.0  # read-only


@pytest.mark.parametrize(
    ("classes", "fragment"),
    [
        ([], "must not be empty"),
        ([("grass", 1.0), ("grass", 2.0)], "duplicate class 'grass'"),
        ([("grass", math.nan)], "must be finite"),
        ([("grass", math.inf)], "must be finite"),
        ([("  ", 1.0)], "must not be blank"),
        ([(3, 1.0)], "expected a string"),
        ([("grass", "cheap")], "expected a number"),
        ([("grass", True)], "expected a number"),
        ("grass", "expected a list of (name, cost) pairs"),
    ],
)
def test_invalid_class_lists_are_refused_with_reasons(classes: object, fragment: str) -> None:
    errs = class_errors(classes, "a photo of a {}")  # type: ignore[arg-type]
    assert any(fragment in e for e in errs), errs


@pytest.mark.parametrize("template", ["a photo", "a {} and a {}", "a {name}", "a {0}", "a {"])
def test_bad_templates(template: str) -> None:
    assert template_errors(template)


def test_initial_invalid_set_raises() -> None:
    with pytest.raises(PromptError, match="duplicate"):
        PromptBank([("a", 1.0), ("a", 1.0)])


def test_embeddings_are_computed_once_per_prompt_set() -> None:
    embed = CountingEmbed()
    bank = PromptBank([("grass", 2.0), ("sky", 4.0)], embed=embed)
    assert len(embed.calls) == 1
    first = bank.current.embeddings
    # Cost-only update: same prompts, the embeddings are reused, the encoder does not run.
    up = bank.update([("grass", 0.5), ("sky", 4.0)])
    assert up.accepted and up.embeddings_reused
    assert len(embed.calls) == 1
    assert bank.current.embeddings is first
    assert bank.current.costs == (0.5, 4.0)
    # A new class: encoder runs for the new tuple.
    bank.update([("grass", 0.5), ("sky", 4.0), ("sand", 1.0)])
    assert len(embed.calls) == 2 and embed.calls[-1][-1] == "a photo of a sand"
    # Back to the first tuple: a cache hit.
    up = bank.update([("grass", 1.0), ("sky", 4.0)])
    assert up.embeddings_reused and len(embed.calls) == 2
    np.testing.assert_array_equal(bank.current.embeddings, first)
    assert bank.cache is not None and bank.cache.hits >= 1


def test_cache_is_bounded_lru() -> None:
    embed = CountingEmbed()
    cache = EmbeddingCache(embed, max_entries=2)
    cache.get(("a",))
    cache.get(("b",))
    cache.get(("a",))  # a is now most recent
    cache.get(("c",))  # evicts b
    assert len(cache) == 2
    _, hit_a = cache.get(("a",))
    _, hit_b = cache.get(("b",))
    assert hit_a and not hit_b


def test_refused_update_leaves_the_running_set_unchanged() -> None:
    embed = CountingEmbed()
    bank = PromptBank([("grass", 2.0), ("sky", 4.0)], embed=embed)
    before = bank.current
    for bad in ([], [("x", 1.0), ("x", 2.0)], [("x", math.nan)], None):
        up = bank.update(bad, template="no placeholder") if bad is None else bank.update(bad)
        assert not up.accepted and up.errors
        assert bank.current is before and up.prompt_set is before
    with pytest.raises(PromptError):
        bank.update([]).raise_for_errors()
    assert len(embed.calls) == 1  # nothing was encoded for refused sets


def test_failing_encoder_refuses_the_update() -> None:
    def embed(prompts: tuple[str, ...]) -> np.ndarray:
        if any("too long" in p for p in prompts):
            raise PromptError(["prompt longer than 77 tokens: 'too long'"])
        return np.zeros((len(prompts), 2))

    bank = PromptBank([("grass", 2.0)], embed=embed)
    before = bank.current
    up = bank.update([("too long", 1.0)])
    assert not up.accepted and "77 tokens" in up.errors[0]
    assert bank.current is before


def test_version_increments_only_on_accepted_updates() -> None:
    bank = PromptBank([("grass", 2.0)])
    v0 = bank.current.version
    bank.update([("grass", 1.0)])
    bank.update([])
    assert bank.current.version == v0 + 1


def test_concurrent_reader_never_sees_a_half_updated_set() -> None:
    """Two consistent sets swapped thousands of times; a reader checks every snapshot it takes."""
    set_a = [("a0", 0.0), ("a1", 1.0), ("a2", 2.0)]
    set_b = [("b0", 10.0), ("b1", 11.0)]
    embed = CountingEmbed()
    bank = PromptBank(set_a, embed=embed)
    stop = threading.Event()
    bad: list[str] = []
    seen = {"a": 0, "b": 0}

    def reader() -> None:
        while not stop.is_set():
            ps = bank.current
            fam = ps.names[0][0]
            want = dict(set_a if fam == "a" else set_b)
            emb = np.asarray(ps.embeddings)
            ok = (
                all(n[0] == fam for n in ps.names)
                and tuple(want) == ps.names
                and tuple(want.values()) == ps.costs
                and emb.shape[0] == len(ps.names)
                and emb[:, 0].tolist() == [float(len(p)) for p in ps.prompts]
            )
            if not ok:
                bad.append(repr(ps))
            seen[fam] += 1

    threads = [threading.Thread(target=reader) for _ in range(2)]
    for t in threads:
        t.start()
    i = 0
    # Swap until the readers have seen both sets many times (at least 2000 swaps), with a short
    # GIL switch interval so that the readers run between swaps on any machine.
    old_interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    try:
        while i < 2000 or min(seen.values()) < 100:
            assert bank.update(set_b if i % 2 == 0 else set_a).accepted
            if i % 7 == 0:
                assert not bank.update([("dup", 1.0), ("dup", 1.0)]).accepted
            i += 1
            assert i < 200_000, f"readers never saw both sets: {seen}"
    finally:
        sys.setswitchinterval(old_interval)
    stop.set()
    for t in threads:
        t.join()
    assert not bad, bad[:3]
    assert seen["a"] > 0 and seen["b"] > 0
    assert len(embed.calls) == 2  # two distinct prompt tuples, each encoded once


def test_concurrent_updaters_serialise() -> None:
    bank = PromptBank([("a", 0.0)], embed=CountingEmbed())
    v0 = bank.current.version

    def writer(k: int) -> None:
        for i in range(200):
            assert bank.update([(f"w{k}", float(i))]).accepted

    ts = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert bank.current.version == v0 + 600
