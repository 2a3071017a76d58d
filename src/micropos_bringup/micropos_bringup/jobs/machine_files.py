"""A run's plant and model: which files, drawn or given, copied into the run folder and named in its summary.

The plant node simulates the *plant* (``plant_file``); the controllers, the estimator and the centring design from
the *model* (``model_file``): docs/UNCERTAINTY.md. A run takes the plant from ``--plant FILE`` (default
micropos_plant's machine.yaml) or draws it around the model with ``--plant-perturbation SEED``, and the model from
``--model FILE`` (default micropos_plant's model.yaml). Both are written into the run folder as ``plant.yaml`` and
``model.yaml`` (a job may edit both trees first: the separation sets the spindle's error, say), so that a run can be
repeated from its folder; :meth:`MachineFiles.summary` names them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from micropos_bringup.jobs.config_files import read_mapping


@dataclass(frozen=True)
class MachineChoice:
    """What the user asked for: a plant file or a perturbation seed (not both), a model file; None = defaults."""

    plant_file: str | None = None
    model_file: str | None = None
    plant_perturbation: int | None = None


@dataclass(frozen=True)
class MachineFiles:
    """The files a run uses, their parsed parameters and where they came from."""

    plant_path: Path
    model_path: Path
    plant: object          # MachineParams of the plant (the truth the job's figures use)
    model: object          # MachineParams of the model (what the nodes believe)
    plant_source: str
    model_source: str

    def summary(self) -> dict:
        return {"plant": {"source": self.plant_source, "file": str(self.plant_path)},
                "model": {"source": self.model_source, "file": str(self.model_path)}}

    def plant_overrides(self) -> dict:
        return {"plant_file": str(self.plant_path.resolve())}

    def model_overrides(self) -> dict:
        return {"model_file": str(self.model_path.resolve())}


def _shown(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it (the summary's ``source``), else as is."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def check_choice(choice: MachineChoice) -> None:
    """Raise ValueError for a plant file together with a perturbation seed, or a seed out of range."""
    seed = choice.plant_perturbation
    if seed is not None and choice.plant_file:
        raise ValueError("--plant and --plant-perturbation exclude each other: the perturbation draws the plant "
                         "around the model")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31):
        raise ValueError(f"--plant-perturbation {seed!r} must be an integer in [0, 2^31)")


def resolve(choice: MachineChoice) -> tuple[dict, str, dict, str]:
    """``(plant tree, plant source, model tree, model source)`` for ``choice``, both validated.

    Raises ValueError (ParameterError is one) naming the file and the key for anything unreadable or invalid.
    """
    from micropos_plant.params import default_model_path, default_params_path, parse_file_tree
    from micropos_plant.uncertainty import draw_plant

    check_choice(choice)
    model_src = Path(choice.model_file) if choice.model_file else default_model_path()
    model_tree = read_mapping(model_src, "model")
    parse_file_tree(model_tree, model_src)   # a bad model is reported against its own file, before any draw
    if choice.plant_perturbation is not None:
        plant_tree, _ = draw_plant(model_tree, choice.plant_perturbation)   # validated by the draw
        plant_source = f"drawn around {_shown(model_src)} with seed {choice.plant_perturbation} (docs/UNCERTAINTY.md)"
    else:
        plant_src = Path(choice.plant_file) if choice.plant_file else default_params_path()
        plant_tree = read_mapping(plant_src, "plant")
        parse_file_tree(plant_tree, plant_src)
        plant_source = _shown(plant_src)
    return plant_tree, plant_source, model_tree, _shown(model_src)


def write_machine_files(choice: MachineChoice, run_dir: Path,
                        edit: Callable[[dict, str], dict] | None = None) -> MachineFiles:
    """Resolve ``choice``, let ``edit(tree, role)`` change each tree (role 'plant' or 'model'), write and parse both.

    Raises ValueError as :func:`resolve`.
    """
    from micropos_plant.params import load_params

    plant_tree, plant_source, model_tree, model_source = resolve(choice)
    if edit is not None:
        plant_tree, model_tree = edit(plant_tree, "plant"), edit(model_tree, "model")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for role, tree, source in (("plant", plant_tree, plant_source), ("model", model_tree, model_source)):
        path = run_dir / f"{role}.yaml"
        header = (f"# The {role} of one micropos run, written by the job from {source}"
                  + (" and edited for the run" if edit is not None else "") + ".\n")
        path.write_text(header + yaml.safe_dump(tree, sort_keys=False), encoding="utf-8")
        paths[role] = path
    return MachineFiles(paths["plant"], paths["model"], load_params(paths["plant"]), load_params(paths["model"]),
                        plant_source, model_source)


def add_machine_options(parser) -> None:
    """``--plant FILE``, ``--model FILE``, ``--plant-perturbation SEED`` on a ``micropos run`` parser."""
    parser.add_argument("--plant", default=None, metavar="FILE",
                        help="the machine the plant simulates (machine.yaml format; default micropos_plant's "
                             "config/machine.yaml)")
    parser.add_argument("--model", default=None, metavar="FILE",
                        help="what the controllers, the estimator and the centring design from (default "
                             "micropos_plant's config/model.yaml)")
    parser.add_argument("--plant-perturbation", type=int, default=None, metavar="SEED",
                        help="simulate a plant drawn around the model from docs/UNCERTAINTY.md's ranges")


def machine_choice(args) -> MachineChoice:
    """The choice the options of :func:`add_machine_options` made, resolved once: ValueError if it is bad."""
    choice = MachineChoice(plant_file=args.plant, model_file=args.model, plant_perturbation=args.plant_perturbation)
    resolve(choice)
    return choice
