#!/usr/bin/env python3
"""Convert a LoFTR Lightning checkpoint to loflat-weights safetensors.

Usage:
    python3 scripts/convert_loftr_ckpt.py INPUT.ckpt OUTPUT.safetensors \\
        [--config loftr] [--fp16]

INPUT.ckpt is either a PyTorch-Lightning checkpoint (a dict whose
``state_dict`` entry holds the weights, e.g. the official LoFTR
``outdoor_ds.ckpt``) or a bare ``name -> tensor`` state dict saved with
``torch.save``.  The checkpoint is loaded on the CPU; objects of classes that
cannot be imported here (yacs ``CfgNode`` in ``hyper_parameters``, Lightning
callbacks, ...) are replaced by inert stand-ins, since only the tensors matter.

The ``matcher.`` prefix that LightningModule wrappers add is stripped once
from every key that carries it; no key is dropped.  The result is written as a
safetensors file (8-byte little-endian header length, JSON header, raw
little-endian tensor bytes, tensors sorted by name) with the metadata
``format=loflat-weights``, ``format_version=1``, ``config`` and ``source``.
Floating-point tensors are stored as F32 (F16 with ``--fp16``) and int64
tensors (BatchNorm ``num_batches_tracked``) as I64.

The file is first written to OUTPUT.tmp and renamed on success, so a failed
run never leaves a partial OUTPUT behind.  Exit status: 0 on success, 1 on a
conversion error, 2 on bad command-line usage.
"""

import argparse
import contextlib
import json
import os
import pickle
import struct
import sys
import types

import numpy as np
import torch

PREFIX = "matcher."
FORMAT_NAME = "loflat-weights"
FORMAT_VERSION = "1"
BN_BUFFER_SUFFIXES = (".running_mean", ".running_var", ".num_batches_tracked")
HEADER_ALIGNMENT = 8


class ConversionError(Exception):
    """A problem with the input or output that ends the conversion."""


# --------------------------------------------------------------------------
# Tolerant checkpoint loading
# --------------------------------------------------------------------------

class MissingClass(dict):
    """Inert stand-in for a pickled class whose module cannot be imported.

    It accepts any constructor arguments, dict items, list items and pickled
    state, so the unpickler can rebuild the surrounding objects.
    """

    def __init__(self, *args, **kwargs):
        super().__init__()
        self.args = args
        self.kwargs = kwargs

    def __setstate__(self, state):
        self.state = state

    def extend(self, items):
        self.__dict__.setdefault("list_items", []).extend(items)


class TolerantUnpickler(pickle.Unpickler):
    """Unpickler that replaces unimportable classes by MissingClass subclasses.

    One subclass is made per missing ``module.name``, so distinct missing
    classes stay distinct (Lightning uses callback classes as dict keys).
    """

    stand_ins = {}

    def find_class(self, module, name):
        try:
            return super().find_class(module, name)
        except (ImportError, AttributeError):
            return self.stand_in(module, name)

    @classmethod
    def stand_in(cls, module, name):
        qualified = f"{module}.{name}"
        if qualified not in cls.stand_ins:
            cls.stand_ins[qualified] = type(
                name, (MissingClass,), {"__module__": module})
        return cls.stand_ins[qualified]


def make_tolerant_pickle_module():
    """Build a copy of the pickle module that unpickles tolerantly."""
    module = types.ModuleType("tolerant_pickle")
    module.__dict__.update(
        {k: v for k, v in vars(pickle).items() if not k.startswith("__")})
    module.Unpickler = TolerantUnpickler
    module.load = lambda f, **kwargs: TolerantUnpickler(f, **kwargs).load()
    return module


@contextlib.contextmanager
def torch_default_pickle(module):
    """Make torch.serialization use ``module`` in place of ``pickle``.

    torch 1.13 replaces any ``pickle_module`` given to torch.load by the
    standard pickle module unless ``weights_only=True``, so the argument
    alone is not enough there; later versions honour the argument.
    """
    saved = torch.serialization.pickle
    torch.serialization.pickle = module
    try:
        yield
    finally:
        torch.serialization.pickle = saved


def load_checkpoint(path):
    """Load a checkpoint file on the CPU, tolerating unimportable classes."""
    if not os.path.exists(path):
        raise ConversionError(f"input file not found: {path}")
    if not os.path.isfile(path):
        raise ConversionError(f"input is not a regular file: {path}")
    tolerant_pickle = make_tolerant_pickle_module()
    try:
        with torch_default_pickle(tolerant_pickle):
            return torch.load(path, map_location="cpu",
                              pickle_module=tolerant_pickle)
    except Exception as exc:
        raise ConversionError(
            f"cannot read {path} as a PyTorch checkpoint: "
            f"{type(exc).__name__}: {exc}") from exc


# --------------------------------------------------------------------------
# State dict extraction
# --------------------------------------------------------------------------

def is_tensor_dict(obj):
    return (isinstance(obj, dict) and len(obj) > 0
            and all(torch.is_tensor(v) for v in obj.values()))


def extract_state_dict(checkpoint, path):
    """Return the weights of a Lightning checkpoint or a bare state dict."""
    if isinstance(checkpoint, dict) and "state_dict" in checkpoint:
        state_dict = checkpoint["state_dict"]
    elif is_tensor_dict(checkpoint):
        state_dict = checkpoint
    else:
        raise ConversionError(
            f"{path} holds a {type(checkpoint).__name__} with neither a "
            "'state_dict' entry nor a name -> tensor mapping")
    if not isinstance(state_dict, dict) or not state_dict:
        raise ConversionError(
            f"the state dict in {path} is empty or not a dict")
    for key, value in state_dict.items():
        if not isinstance(key, str):
            raise ConversionError(f"state dict key {key!r} is not a string")
        if not torch.is_tensor(value):
            raise ConversionError(
                f"state dict entry '{key}' is a {type(value).__name__}, "
                "not a tensor")
    return state_dict


def strip_prefix(state_dict):
    """Strip PREFIX once from each key; return (tensors, unprefixed keys)."""
    tensors = {}
    unprefixed = []
    for key, tensor in state_dict.items():
        if key.startswith(PREFIX):
            name = key[len(PREFIX):]
        else:
            name = key
            unprefixed.append(key)
        if name in tensors:
            raise ConversionError(
                f"two state dict keys map to '{name}' after stripping "
                f"'{PREFIX}'")
        tensors[name] = tensor
    return tensors, unprefixed


def is_bn_buffer(name):
    return name.endswith(BN_BUFFER_SUFFIXES)


def count_learnable(tensors):
    return sum(t.numel() for name, t in tensors.items()
               if not is_bn_buffer(name))


# --------------------------------------------------------------------------
# safetensors writing
# --------------------------------------------------------------------------

def to_numpy(name, tensor, fp16):
    """Return (safetensors dtype, little-endian contiguous numpy array)."""
    tensor = tensor.detach().cpu().contiguous()
    if tensor.is_floating_point():
        if fp16:
            array = tensor.to(torch.float16).numpy()
            new_infs = (np.isinf(array).sum()
                        - torch.isinf(tensor).sum().item())
            if new_infs:
                print(f"warning: {new_infs} value(s) of '{name}' overflow "
                      "float16", file=sys.stderr)
            return "F16", array.astype("<f2", copy=False)
        array = tensor.to(torch.float32).numpy()
        return "F32", array.astype("<f4", copy=False)
    if tensor.dtype == torch.int64:
        return "I64", tensor.numpy().astype("<i8", copy=False)
    raise ConversionError(
        f"tensor '{name}' has unsupported dtype {tensor.dtype}")


def build_header(arrays, metadata):
    """Return the space-padded UTF-8 JSON header for (name, dtype, array)."""
    header = {"__metadata__": metadata}
    offset = 0
    for name, dtype, array in arrays:
        header[name] = {"dtype": dtype, "shape": list(array.shape),
                        "data_offsets": [offset, offset + array.nbytes]}
        offset += array.nbytes
    data = json.dumps(header, ensure_ascii=False,
                      separators=(",", ":")).encode("utf-8")
    padding = -len(data) % HEADER_ALIGNMENT
    return data + b" " * padding


def write_safetensors(path, tensors, metadata, fp16):
    """Write tensors (sorted by name) to path via path.tmp and a rename."""
    arrays = [(name, *to_numpy(name, tensors[name], fp16))
              for name in sorted(tensors)]
    header = build_header(arrays, metadata)
    tmp_path = path + ".tmp"
    try:
        with open(tmp_path, "wb") as out:
            out.write(struct.pack("<Q", len(header)))
            out.write(header)
            for _, _, array in arrays:
                out.write(array.tobytes())
        os.replace(tmp_path, path)
    except OSError as exc:
        raise ConversionError(f"cannot write {path}: {exc}") from exc
    finally:
        if os.path.exists(tmp_path):
            os.remove(tmp_path)
    return [dtype for _, dtype, _ in arrays]


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------

def check_output_dir(path):
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ConversionError(f"output directory does not exist: {directory}")


def print_summary(tensors, unprefixed, dtypes, output):
    counts = {d: dtypes.count(d) for d in sorted(set(dtypes))}
    print(f"tensors:               {len(tensors)} "
          f"({', '.join(f'{n} {d}' for d, n in counts.items())})")
    print(f"learnable parameters:  {count_learnable(tensors):,} "
          "(excluding BatchNorm running stats)")
    if unprefixed:
        print(f"keys without '{PREFIX}' prefix "
              f"({len(unprefixed)}, kept as is):")
        for key in unprefixed:
            print(f"  {key}")
    else:
        print(f"keys without '{PREFIX}' prefix: none")
    missing = sorted(TolerantUnpickler.stand_ins)
    if missing:
        print("unimportable classes replaced by stand-ins: "
              + ", ".join(missing))
    print(f"wrote {output} ({os.path.getsize(output):,} bytes)")


def parse_args(argv):
    parser = argparse.ArgumentParser(
        description="Convert a LoFTR checkpoint to loflat-weights "
                    "safetensors.")
    parser.add_argument("input", help="input .ckpt / .pth file")
    parser.add_argument("output", help="output .safetensors file")
    parser.add_argument("--config", default="loftr",
                        help="model config name stored in the metadata "
                             "(default: loftr)")
    parser.add_argument("--fp16", action="store_true",
                        help="store floating-point tensors as F16")
    return parser.parse_args(argv)


def convert(args):
    check_output_dir(args.output)
    checkpoint = load_checkpoint(args.input)
    state_dict = extract_state_dict(checkpoint, args.input)
    tensors, unprefixed = strip_prefix(state_dict)
    metadata = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "config": args.config,
        "source": f"converted from {os.path.basename(args.input)} "
                  "by scripts/convert_loftr_ckpt.py",
    }
    dtypes = write_safetensors(args.output, tensors, metadata, args.fp16)
    print_summary(tensors, unprefixed, dtypes, args.output)


def main(argv=None):
    args = parse_args(argv)
    try:
        convert(args)
    except ConversionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
