#!/usr/bin/env python3
"""Build a fake LoFTR PyTorch-Lightning checkpoint for converter tests.

Usage:
    python3 tests/make_fake_loftr_ckpt.py TSV OUTPUT.ckpt [--seed S]
        [--checksums FILE]

TSV is the key list ``outdoor_ds_state_dict_keys.tsv`` (columns: key without
the ``matcher.`` prefix, shape as a JSON list, kind ``param``/``buffer``;
lines starting with ``#`` are comments).  For every row the checkpoint gets a
tensor ``matcher.<key>`` of that shape: float32 normal noise for parameters
and ``running_mean``, positive float32 values for ``running_var`` and an int64
scalar for ``num_batches_tracked``.

The tensors sit in a Lightning-style dict (epoch, global_step,
pytorch-lightning_version, state_dict, optimizer_states, callbacks,
hyper_parameters).  ``hyper_parameters["config"]`` is an instance of a class
from a module written to a temporary directory and deleted after saving, and
``callbacks`` is keyed by a class from the same module, so a loader reading
the file later cannot import them, as with yacs/Lightning classes in the
official checkpoint.

``--checksums FILE`` also writes one line per tensor, ``name<TAB>sum``
(float64 sum of its values, key without the prefix), so that a test in
another language can check the converted values without reading the .ckpt.
"""

import argparse
import importlib
import json
import sys
import tempfile
from pathlib import Path

import torch

THROWAWAY_MODULE = "fake_loftr_throwaway_config"
THROWAWAY_SOURCE = '''
class CfgNode(dict):
    """Mimics yacs.config.CfgNode: a dict with extra instance attributes."""

    def __init__(self, init_dict=None):
        super().__init__(init_dict or {})
        self.__dict__["__immutable__"] = False


class ModelCheckpoint:
    """Mimics a Lightning callback class (used as a dict key)."""
'''


def read_tsv(path):
    """Return [(key, shape, kind)] from the key-list TSV."""
    rows = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        key, shape, kind = line.split("\t")
        rows.append((key, json.loads(shape), kind))
    return rows


def make_tensor(key, shape, kind, generator):
    """Return a plausible tensor for one state dict entry."""
    if key.endswith(".num_batches_tracked"):
        return torch.randint(1, 100000, shape, generator=generator,
                             dtype=torch.int64)
    if key.endswith(".running_var"):
        return torch.rand(shape, generator=generator) + 0.1
    if kind == "param" or key.endswith(".running_mean"):
        return torch.randn(shape, generator=generator)
    raise ValueError(f"unknown buffer kind for '{key}'")


def make_state_dict(rows, seed):
    generator = torch.Generator().manual_seed(seed)
    return {f"matcher.{key}": make_tensor(key, shape, kind, generator)
            for key, shape, kind in rows}


def save_with_throwaway_classes(state_dict, output):
    """torch.save a Lightning-style dict using classes of a deleted module."""
    with tempfile.TemporaryDirectory() as tmp_dir:
        module_file = Path(tmp_dir) / f"{THROWAWAY_MODULE}.py"
        module_file.write_text(THROWAWAY_SOURCE, encoding="utf-8")
        sys.path.insert(0, tmp_dir)
        try:
            module = importlib.import_module(THROWAWAY_MODULE)
            config = module.CfgNode(
                {"loftr": module.CfgNode({"resolution": (8, 2)})})
            checkpoint = {
                "epoch": 29,
                "global_step": 123,
                "pytorch-lightning_version": "1.3.5",
                "state_dict": state_dict,
                "optimizer_states": [{
                    "state": {0: {"exp_avg": torch.zeros(4)}},
                    "param_groups": [{"lr": 6e-3, "params": [0]}],
                }],
                "callbacks": {module.ModelCheckpoint: {
                    "best_model_score": torch.tensor(0.5)}},
                "hyper_parameters": {"config": config},
            }
            torch.save(checkpoint, output)
        finally:
            sys.path.remove(tmp_dir)
            sys.modules.pop(THROWAWAY_MODULE, None)


def write_checksums(state_dict, path):
    """Write 'name<TAB>sum' per tensor, names without the matcher. prefix."""
    lines = [f"{key[len('matcher.'):]}\t{tensor.double().sum().item():.17g}"
             for key, tensor in sorted(state_dict.items())]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def parse_args(argv):
    parser = argparse.ArgumentParser(
        description="Build a fake LoFTR Lightning checkpoint from a key TSV.")
    parser.add_argument("tsv",
                        help="key list (outdoor_ds_state_dict_keys.tsv)")
    parser.add_argument("output", help="output .ckpt file")
    parser.add_argument("--seed", type=int, default=0,
                        help="random seed (default: 0)")
    parser.add_argument("--checksums",
                        help="also write 'name<TAB>sum' lines to this file")
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    state_dict = make_state_dict(read_tsv(args.tsv), args.seed)
    save_with_throwaway_classes(state_dict, args.output)
    if args.checksums:
        write_checksums(state_dict, args.checksums)
    print(f"wrote {args.output} ({len(state_dict)} tensors)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
