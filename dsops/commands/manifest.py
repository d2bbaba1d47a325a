"""`dsops manifest roots` / `dsops manifest relocate`: where a manifest's sources are, and pointing them elsewhere."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit
from dsops.core.errors import UsageError

NAME = "manifest"
HELP = "show where a manifest's sources are, or relocate them (data moved, cloned or mounted elsewhere)"
DESCRIPTION = """\
A manifest stores each source's root relative to its own folder (data under it) or to the project root (the
nearest folder above holding .git or .dvc), absolute only where neither applies; so a dataset folder carrying its
manifest, or a repository with manifests and data, can move or be cloned anywhere. When only the data moved:

  dsops manifest roots m.jsonl                                  # each source: stored root, resolved, present?
  dsops manifest relocate m.jsonl --root val=/mnt/data/val      # same version; checks 20 sha256s per source there
  dsops manifest relocate m.jsonl --root val=../val -o moved.jsonl --check all

or keep the manifest as it is and map the source on this machine in a roots file (schemas/roots.schema.json):
dsops-roots.yaml in the manifest's folder or above, or $DSOPS_ROOTS. Relocating never changes the version (roots
are not part of the content hash); it fails, writing nothing, when a checked image is missing or differs.
"""


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="manifest_command", metavar="ACTION", required=True)
    r = sub.add_parser("roots", help="each source's stored root, where it resolves here, and whether it is there")
    r.add_argument("manifest", help="manifest (.jsonl)")
    add_json_flag(r)
    r.set_defaults(_sub=_roots)
    m = sub.add_parser("relocate", help="point sources at the folder their data now lives in (same version)")
    m.add_argument("manifest", help="manifest (.jsonl)")
    m.add_argument("--root", action="append", required=True, metavar="SOURCE=DIR",
                   help="the source's new root (repeatable)")
    m.add_argument("-o", "--output", help="manifest to write (default: the input, replaced atomically)")
    m.add_argument("--check", default="20", help="images per source whose sha256 is checked at the new root "
                                                 "(a number, or 'all'; default 20)")
    add_json_flag(m)
    m.set_defaults(_sub=_relocate)


def run(args) -> int:
    return args._sub(args)


def _roots(args) -> int:
    import os

    from dsops.core.manifest import Manifest

    m = Manifest.read(args.manifest)
    rows = []
    for s in m.sources:
        mine = [x for x in m.samples if x.source == s.name]
        present = sum(1 for x in mine if os.path.lexists(os.path.join(s.root, x.image))) \
            if os.path.isdir(s.root) else 0
        o = m.origins.get(s.name)
        rows.append({"source": s.name, "root": s.root, "how": o.describe() if o else "", "exists":
                     os.path.isdir(s.root), "images": len(mine), "present": present})
    lines = [f"{args.manifest}: version {m.version}"]
    for r in rows:
        state = f"{r['present']}/{r['images']} images present" if r["exists"] else "MISSING"
        lines.append(f"  {r['source']}: {r['root']}  [{state}]  ({r['how']})")
    if any(r["present"] < r["images"] for r in rows):
        lines.append(f"  fix: dsops manifest relocate {args.manifest} --root SOURCE=NEW_DIR")
    emit(args, {"manifest": args.manifest, "version": m.version, "sources": rows}, "\n".join(lines))
    return 0 if all(r["present"] == r["images"] for r in rows) else 1


def _relocate(args) -> int:
    from dsops.core import roots
    from dsops.core.manifest import Manifest

    moves = {}
    for item in args.root:
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise UsageError(f"--root {item!r} is not SOURCE=DIR", fix="e.g. --root val=/mnt/data/val")
        moves[name] = folder
    if args.check == "all":
        check = None
    elif args.check.isdigit():
        check = int(args.check)
    else:
        raise UsageError(f"--check {args.check!r} is not a number or 'all'", fix="e.g. --check 50")
    m = Manifest.read(args.manifest, mapping=False)  # relocation writes stored roots, not this machine's mapping
    names = [s.name for s in m.sources]
    for name in moves:
        if name not in names:
            import difflib

            near = difflib.get_close_matches(name, names, n=1)
            raise UsageError(f"the manifest has no source named {name!r}", file=args.manifest,
                             fix=(f"did you mean {near[0]!r}? " if near else "") + f"sources: {', '.join(names)}")
    new, doc = roots.relocate(m, moves, check=check)
    out = args.output or args.manifest
    version = new.write(out)
    assert version == m.content_hash()  # roots are not part of the version
    lines = [f"{out}: version {new.version} (unchanged)"]
    for name, d in doc.items():
        lines.append(f"  {name}: {d['old_root']} -> {d['new_root']}  ({d['checked']} of {d['images']} sha256 "
                     "checked, all match)")
    emit(args, {"manifest": str(out), "version": version, "sources": doc}, "\n".join(lines))
    return 0
