"""The image decoder's transposed convs with and without their bias inside (a benchmark).

seex's :class:`~seex.nets.ConvDecoder` runs each transposed conv without bias and adds the bias
after it (:func:`seex.nets.conv.channel_bias`, gradient summed per channel over contiguous rows).
The reference is the decoder's own ``nn.Sequential`` of ``ConvTranspose2d`` layers, whose
oneDNN backward computes the bias gradient itself. Times forward + backward of the whole decoder
(``[B·T]`` features → images, gradient into the features and every parameter) for a 3-channel
(Dreamer) and a 6-channel (SeeX: image + mask logits) output, in fp32 (where seex keeps the
bias inside, so that ratio shows the noise) and under bf16 autocast, and checks that both
paths give the same images. Prints each ratio ``sequential / seex`` measured in this process.

    python bench/decoder.py --preset small --threads 1
"""

from __future__ import annotations

import argparse
import functools
import json
from pathlib import Path

import torch
from timing import interleaved_ms, machine

from seex.agent import load_agent_config
from seex.nets import ConvDecoder


def sequential(decoder: ConvDecoder, feat: torch.Tensor) -> torch.Tensor:
    """The reference: the decoder's layers as PyTorch modules (bias inside each conv)."""
    x = decoder.first_layer(decoder.linear(feat).reshape(-1, decoder.width))
    return decoder.net[1:](x).reshape(*feat.shape[:-1], decoder.outputs, 64, 64)


def time_passes(functions: dict, feat: torch.Tensor, grad: torch.Tensor, precision: str,
                repeats: int) -> dict[str, float]:
    """Median ms of ``function(feat).backward(grad)`` for each function, the functions taking
    turns pass by pass (``timing.interleaved_ms``)."""

    def passes(function):
        def one_pass() -> None:
            with torch.autocast("cpu", torch.bfloat16, enabled=precision == "bf16"):
                out = function(feat)
            out.backward(grad.to(out.dtype))

        return one_pass

    return interleaved_ms({name: passes(f) for name, f in functions.items()}, repeats)


def main() -> None:
    """Time both paths for every output size and precision; print and write the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="small", help="sizes of this agent preset")
    parser.add_argument("--frames", type=int, default=None,
                        help="B·T decoded at once (default: the preset's batch)")
    parser.add_argument("--repeats", type=int, default=6, help="timed passes (median)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", default="bench/results/decoder.json", help="JSON file")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    config = load_agent_config(args.preset, "seex", "walker", [])
    wm = config.world_model
    frames = args.frames or config.batch_size * config.batch_length
    feat_size = wm.deter + wm.stoch * wm.classes
    rows = {}
    for outputs in (3, 6):
        torch.manual_seed(0)
        decoder = ConvDecoder(feat_size, wm.decoder_depth, outputs)
        feat = torch.randn(frames, feat_size, requires_grad=True)
        grad = torch.randn(frames, outputs, 64, 64)
        for precision in ("fp32", "bf16"):
            with torch.no_grad(), torch.autocast("cpu", torch.bfloat16,
                                                 enabled=precision == "bf16"):
                tolerance = 1e-4 if precision == "fp32" else 2e-2
                torch.testing.assert_close(decoder(feat).float(),
                                           sequential(decoder, feat).float(),
                                           rtol=tolerance, atol=tolerance)
            paths = {"seex": decoder, "sequential": functools.partial(sequential, decoder)}
            ms = time_passes(paths, feat, grad, precision, args.repeats)
            key = f"{outputs}ch_{precision}"
            rows[key] = {"ms_seex": ms["seex"], "ms_sequential": ms["sequential"],
                         "sequential_over_seex": ms["sequential"] / ms["seex"]}
            print(f"{outputs} channels {precision}: seex {ms['seex']:7.1f} ms, bias inside the "
                  f"convs {ms['sequential']:7.1f} ms ({rows[key]['sequential_over_seex']:.2f}×)")
    result = {"machine": machine(),
              "preset": args.preset, "frames": frames, "threads": args.threads,
              "torch": torch.__version__, "forward_backward": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
