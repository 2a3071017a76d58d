"""``micropos identify BAG``: fit the table's slides from a recorded identification manoeuvre.

Per axis: moving mass, viscous friction, static and Coulomb friction (each direction and their mean), with the
motor and drive values held at the model's (``--model``, default micropos_plant's config/model.yaml): position
data cannot separate them (:mod:`micropos_control.identification`). ``--out FILE`` writes a model file that every
``--model`` takes. Exit status: 0 fitted, 2 a bag that cannot be read, holds no manoeuvre, or too little of it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("identify", help="fit the table's slides from a bag of './micropos run identify'",
                       description=__doc__.split("\n\n", 1)[1])
    p.add_argument("bag", help="bag directory (or .mcap file) with an identification manoeuvre")
    p.add_argument("--axis", choices=("x", "y", "both"), default="both")
    p.add_argument("--model", default=None, metavar="FILE",
                   help="the model whose motor and drive values are held (default micropos_plant's config/model.yaml)")
    p.add_argument("--out", default=None, metavar="MODEL.yaml", help="write the identified model file")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    import yaml

    from micropos_bag.reader import BagError
    from micropos_bringup.jobs.config_files import read_mapping
    from micropos_bringup.jobs.identify import axis_table, identify_bag, write_model_file
    from micropos_plant.params import default_model_path, parse_file_tree

    name = "micropos identify"
    axes = ("x", "y") if args.axis == "both" else (args.axis,)
    try:
        model_path = Path(args.model) if args.model else default_model_path()
        model_tree = read_mapping(model_path, "model")
        model = parse_file_tree(model_tree, model_path)
        result = identify_bag(args.bag, model, axes)
        if args.out:
            write_model_file(Path(args.out), model_tree, result, str(args.bag))
    except (BagError, ValueError, OSError, yaml.YAMLError) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    result["model"] = str(model_path)
    if args.out:
        result["out"] = str(args.out)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{name}: {args.bag}")
    for line in axis_table(result, str(model_path)):
        print(line)
    if args.out:
        print(f"  identified model: {args.out}")
    return 0
