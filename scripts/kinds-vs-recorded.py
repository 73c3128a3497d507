#!/usr/bin/env python3
"""The replay's kinds against the recordings' own evidence, read another way.

For every change, the protocol recorded its own largest non-affine
displacement across the bracket and the bracket's relative width in P; this
reads them with the official `mcap` reader (not jamrec's) and calls a change
continuous when the displacement is below 1e-7 sigma_s and |dP/P| below 1e-6,
discontinuous when the displacement exceeds 1e-5, "between" otherwise, and
"unjammed" at a collapse or re-jamming. It then tabulates these against the
replay's kinds and lists every clear disagreement (a point or degenerate
change that is discontinuous, or a jump that is continuous).

    jamreplay changes --json runs/ > changes.json
    ~/.cache/jamrec-venv/bin/python scripts/kinds-vs-recorded.py changes.json runs/
"""
import collections
import glob
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main():
    replay = {r["run_id"]: r["changes"] for r in json.load(open(sys.argv[1])) if "changes" in r}
    conf, odd = collections.Counter(), []
    for path in sorted(glob.glob(f"{sys.argv[2]}/**/*.mcap", recursive=True)):
        run_id = path.rsplit("/", 1)[-1][: -len(".mcap")]
        with open(path, "rb") as f:
            recorded = [m for _, ch, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
                        if ch.topic == "/contacts/change"]
        for m, c in zip(recorded, replay.get(run_id, [])):
            if m.upper.pressure == 0 or m.lower.pressure == 0:
                ev = "unjammed"
            elif m.max_nonaffine_displacement < 1e-7 and abs(m.relative_width) < 1e-6:
                ev = "continuous"
            elif m.max_nonaffine_displacement > 1e-5:
                ev = "discontinuous"
            else:
                ev = "between"
            conf[(c["kind"], ev)] += 1
            continuous = c["kind"] in ("point", "degenerate")
            if (continuous and ev in ("discontinuous", "unjammed")) or (c["kind"] == "jump" and ev == "continuous"):
                odd.append((run_id, c["change_index"], c["kind"], ev, m.max_nonaffine_displacement, m.relative_width))
    print("replay kind, recorded evidence: count")
    for k, v in sorted(conf.items()):
        print(f"  {k[0]:>10}, {k[1]:<13}: {v}")
    print(f"clear disagreements: {len(odd)}")
    for o in odd:
        print("  ", o)


if __name__ == "__main__":
    main()
