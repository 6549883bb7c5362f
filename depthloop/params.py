"""Read and check ``params.yaml`` into one typed model per section, with messages that say the fix.

``load_params()`` returns a :class:`Params`; stages read ``params.train.epochs`` and so on.
Field order is ``params.yaml``'s order and every value keeps its YAML type, so
``params.train.model_dump()`` is the dict ``yaml.safe_load`` gives for that section (checkpoints
store it).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from depthloop.errors import DepthloopError

PARAMS_FILE = "params.yaml"
CHAIN_ERROR = "depthloop_loop"  # error type of the loop checks: their message is the whole story

# PyYAML reads YAML 1.1, where a float needs a dot: `1e9` is the string '1e9', `1.0e9` a float.
EXPONENT_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _exponent_string_as_number(value: Any) -> Any:
    """'1e9' (a YAML 1.1 string) -> 1e9: what the user wrote is a number."""
    if isinstance(value, str) and EXPONENT_NUMBER.fullmatch(value.strip()):
        return float(value)
    return value


# Each type carries what a message says was expected (its description).
PositiveInt = Annotated[int, Field(gt=0, description="a positive integer")]
NonNegativeInt = Annotated[int, Field(ge=0, description="a non-negative integer")]
PositiveNumber = Annotated[
    float,
    BeforeValidator(_exponent_string_as_number),
    Field(gt=0, allow_inf_nan=False, description="a positive number"),
]
NonNegativeNumber = Annotated[
    float,
    BeforeValidator(_exponent_string_as_number),
    Field(ge=0, allow_inf_nan=False, description="a non-negative number"),
]
Probability = Annotated[
    float,
    BeforeValidator(_exponent_string_as_number),
    Field(ge=0, le=1, allow_inf_nan=False, description="a probability in [0, 1]"),
]
NumberRange = Annotated[
    list[PositiveNumber],
    Field(min_length=2, max_length=2, description="[low, high], two positive numbers"),
]
CountRange = Annotated[
    list[PositiveInt],
    Field(min_length=2, max_length=2, description="[low, high], two positive integers"),
]
Flag = Annotated[bool, Field(description="true or false")]
Name = Annotated[str, Field(min_length=1, description="a non-empty string")]


def _each_once(names: list[str]) -> list[str]:
    """Refuse a list naming a split twice: its frames would be read, written and scored twice."""
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise PydanticCustomError(
            CHAIN_ERROR, f"data.splits lists {', '.join(twice)} twice; list each split once"
        )
    return names


SplitNames = Annotated[
    list[Name],
    Field(min_length=1, description="a non-empty list of split names"),
    AfterValidator(_each_once),
]
FrameCounts = Annotated[
    dict[Name, PositiveInt],
    Field(min_length=1, description="a mapping split -> positive frame count"),
]


def _fresh(value: Any) -> Any:
    """A copy of nested dicts / lists whose strings are new objects, as a YAML parser makes."""
    if isinstance(value, dict):
        return {_fresh(key): _fresh(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_fresh(item) for item in value]
    if isinstance(value, str):
        return value.encode().decode()  # decoding builds a new str (as the YAML reader did)
    return value


def one_of(*options: str) -> Any:
    """The ``Field`` of a key that takes one of ``options``: its description names them. The
    key's type is ``Annotated[Literal[<the same options>], one_of(<the options>)]``, spelled out
    so a type checker reads it."""
    return Field(description=f"one of {options}")


DataSource = Annotated[Literal["synthetic", "cityscapes"], one_of("synthetic", "cityscapes")]
Resize = Annotated[Literal["nearest", "linear"], one_of("nearest", "linear")]
LossKind = Annotated[Literal["image", "masked"], one_of("image", "masked")]
DeviceName = Annotated[Literal["auto", "cpu", "cuda"], one_of("auto", "cpu", "cuda")]
CompletionTarget = Annotated[
    Literal["generation_k", "hidden_measurements"],
    one_of("generation_k", "hidden_measurements"),
]
Supervision = Annotated[
    Literal["ground_truth", "hidden_measurements"],
    one_of("ground_truth", "hidden_measurements"),
]


class Section(BaseModel):
    """One params.yaml section: unknown keys refused, no coercion (1 is not true, '8' not 8)."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

    def plain(self) -> dict[str, Any]:
        """The section as ``yaml.safe_load`` gives it, for a checkpoint to store.

        Equal to ``model_dump()``, and pickled to the same bytes as the loaded YAML: pickle writes
        a string object it has already written as a back-reference, and ``model_dump()``'s keys
        are the interned field names that a checkpoint's ``model_args`` also use
        (``"base_width"``), so the bare dump would store the same values as other bytes.
        """
        return _fresh(self.model_dump())


class DataParams(Section):
    source: DataSource
    root: Name
    splits: SplitNames


class SynthesizeParams(Section):
    width: PositiveInt
    height: PositiveInt
    seed: NonNegativeInt
    frames: FrameCounts
    workers: PositiveInt
    baseline_m: PositiveNumber
    fx_px: PositiveNumber
    max_disparity: PositiveInt
    block_size: PositiveInt


class PrepareParams(Section):
    width: PositiveInt
    height: PositiveInt
    resize: Resize
    panels: NonNegativeInt


class Iteration(Section):
    prev: NonNegativeInt


def _chain_error(message: str) -> PydanticCustomError:
    # no context: the message is already formatted (its braces are literal)
    return PydanticCustomError(CHAIN_ERROR, message)


class LoopParams(Section):
    iterations: Annotated[
        dict[str, Iteration],
        Field(description='the chain "1": {prev: 0}, "2": {prev: 1}, ...'),
    ]
    final: PositiveInt

    @field_validator("iterations", mode="before")
    @classmethod
    def _is_a_chain(cls, iterations: Any) -> Any:
        """``"1": {prev: 0}, "2": {prev: 1}, ...`` with quoted keys, as DVC's foreach needs."""
        if not isinstance(iterations, dict) or not iterations:
            raise _chain_error(
                "loop.iterations must be a non-empty mapping k -> {prev: k - 1}, "
                f"found {iterations!r}"
            )
        for position, (key, item) in enumerate(iterations.items(), start=1):
            if not isinstance(key, str):
                raise _chain_error(
                    f'loop.iterations key {key!r} must be quoted ("{key}": {{prev: ...}}): '
                    "DVC's foreach makes no stages from integer keys"
                )
            if (
                key != str(position)
                or not isinstance(item, dict)
                or item.get("prev") != position - 1
            ):
                raise _chain_error(
                    f"loop.iterations is not a chain: {key}: {item!r}, "
                    f'expected "{position}": {{prev: {position - 1}}}'
                )
        return iterations

    @model_validator(mode="after")
    def _final_is_last(self) -> LoopParams:
        last = len(self.iterations)
        if self.final != last:
            raise _chain_error(
                f"loop.final is {self.final} but loop.iterations ends at k = {last}; "
                "set loop.final to the last k"
            )
        return self

    @property
    def ks(self) -> list[int]:
        """The loop's iterations, 1 .. K."""
        return [int(key) for key in self.iterations]


class TrainParams(Section):
    epochs: PositiveInt
    batch_size: PositiveInt
    lr: PositiveNumber
    base_width: PositiveInt
    depth: PositiveInt
    loss: LossKind
    target_scale: PositiveNumber
    seed: NonNegativeInt
    num_workers: NonNegativeInt
    nproc: PositiveInt
    device: DeviceName


class PredictParams(Section):
    batch_size: PositiveInt
    workers: PositiveInt


class CompletionParams(Section):
    use_rgb: Flag
    target: CompletionTarget
    base_width: PositiveInt
    depth: PositiveInt
    separable: Flag
    epochs: PositiveInt
    batch_size: PositiveInt
    lr: PositiveNumber
    seed: NonNegativeInt
    timing_frames: PositiveInt


class GuidedParams(Section):
    supervisions: Annotated[
        dict[Name, Supervision],
        Field(min_length=1, description="a mapping name -> ground_truth | hidden_measurements"),
    ]
    default: Name
    base_width: PositiveInt
    depth: PositiveInt
    separable: Flag
    epochs: PositiveInt
    batch_size: PositiveInt
    lr: PositiveNumber
    photometric_weight: NonNegativeNumber
    residual_fraction: NonNegativeNumber
    use_randomised: Flag
    seed: NonNegativeInt

    @model_validator(mode="after")
    def _default_is_trained(self) -> GuidedParams:
        if self.default not in self.supervisions:
            raise _chain_error(
                f"guided.default is {self.default!r}, not a key of guided.supervisions "
                f"{list(self.supervisions)}; name one of them"
            )
        return self


class ShiftedParams(Section):
    """The shifted test set's camera and size; the other synthesize keys are shared."""

    width: PositiveInt
    height: PositiveInt
    fx_px: PositiveNumber
    max_disparity: PositiveInt
    seed: NonNegativeInt
    frames: FrameCounts


class RealParams(Section):
    """The real stereo frames evaluate_real scores every fill on (names of
    ``depthloop.data.real_frames.REAL_FRAMES``)."""

    frames: list[str] = Field(min_length=1)
    # names of ``depthloop.stereo.matcher.MATCHERS``: each measures every frame, a group each
    matchers: list[str] = Field(min_length=1)


class RandomisedParams(Section):
    """The randomised set: size, frames, and the ranges each frame's rig and scene draw from."""

    width: PositiveInt
    height: PositiveInt
    seed: NonNegativeInt
    frames: FrameCounts
    workers: PositiveInt
    fx_px: NumberRange
    baseline_m: NumberRange
    nearest_disparity_px: NumberRange
    background_disparity_px: NumberRange
    objects: CountRange
    plain_probability: Probability
    search_margin_px: NonNegativeNumber
    block_size: PositiveInt

    @model_validator(mode="after")
    def _ranges_ascend(self) -> RandomisedParams:
        for name in (
            "fx_px",
            "baseline_m",
            "nearest_disparity_px",
            "background_disparity_px",
            "objects",
        ):
            low, high = getattr(self, name)
            if low > high:
                raise _chain_error(
                    f"randomised.{name} is [{low}, {high}]: write it as [low, high], low <= high"
                )
        return self


class ConfidenceParams(Section):
    """The classical fills' expected-error table (``depthloop.fill.confidence``): the split of
    the randomised tree it is fitted on, its bin edges (px, rising) and the smallest bin."""

    split: str
    distance_edges_px: list[float] = Field(min_length=1)
    gap_edges_px: list[float] = Field(min_length=1)
    spread_edges_px: list[float] = Field(min_length=1)
    min_bin_pixels: PositiveInt


class EvaluateParams(Section):
    donor_offset: PositiveInt
    panel_frame: NonNegativeInt


class Params(Section):
    """The whole params.yaml, one typed section per stage."""

    data: DataParams
    synthesize: SynthesizeParams
    prepare: PrepareParams
    loop: LoopParams
    train: TrainParams
    predict: PredictParams
    completion: CompletionParams
    guided: GuidedParams
    shifted: ShiftedParams
    real: RealParams
    randomised: RandomisedParams
    confidence: ConfidenceParams
    evaluate: EvaluateParams


def _section_types() -> dict[str, type[Section]]:
    """Section name -> its model, in params.yaml's order (each field of Params is a Section)."""
    sections: dict[str, type[Section]] = {}
    for name, field in Params.model_fields.items():
        assert isinstance(field.annotation, type) and issubclass(field.annotation, Section)
        sections[name] = field.annotation
    return sections


SECTIONS = _section_types()


def _expected(section: str, key: str) -> str:
    field = SECTIONS[section].model_fields.get(key)
    return field.description if field is not None and field.description else "a valid value"


def _problems(error: ValidationError, params: dict) -> list[str]:
    """One clause per problem, grouped like a reader fixes them: sections, keys, values."""
    # an unknown section is a key of the YAML mapping: not always a string (`1: ...`)
    unknown_sections: list[int | str] = []
    unknown_keys: dict[str, list[str]] = {}  # known section -> its unknown section.key
    missing: list[str] = []
    values: list[str] = []
    for item in error.errors(include_url=False):
        loc, kind = item["loc"], item["type"]
        dotted = ".".join(str(part) for part in loc[:2])
        if kind == CHAIN_ERROR:
            values.append(item["msg"])
        elif kind == "extra_forbidden" and len(loc) == 1:
            unknown_sections.append(loc[0])
        elif kind == "extra_forbidden" and len(loc) == 2:
            unknown_keys.setdefault(str(loc[0]), []).append(dotted)  # a field name of Params
        elif kind == "missing" and len(loc) == 1:
            missing.append(str(loc[0]))  # a field name of Params
        elif kind == "missing" and len(loc) == 2:
            missing.append(dotted)
        elif len(loc) == 1:
            found = params[loc[0]]
            values.append(f"section '{loc[0]}' must be a mapping of keys, found {found!r}")
        else:
            # a known section and one of its fields: both field names
            section, key = str(loc[0]), str(loc[1])
            found = params[section][key]
            values.append(
                f"{dotted} must be {_expected(section, key)}, found {found!r} ({item['msg']})"
            )
    problems = []
    if unknown_sections:
        problems.append(
            f"unknown section(s) {sorted(unknown_sections)}; known: {list(SECTIONS)} "
            "(fix the spelling or remove it)"
        )
    for section, keys in unknown_keys.items():
        known = list(SECTIONS[section].model_fields)
        problems.append(
            f"unknown key(s) {sorted(keys)}; known: {known} (fix the spelling or remove it)"
        )
    if missing:  # a section or a section.key
        kind = "key(s)" if all("." in name for name in missing) else "section(s) / key(s)"
        problems.append(
            f"missing {kind} {missing}: add them (the shipped params.yaml has each with its reason)"
        )
    return problems + values


def validate(params: Any, source: str | Path = PARAMS_FILE) -> Params:
    """Check sections, keys, values and the loop chain of a loaded params.yaml; type them."""
    if not isinstance(params, dict):
        raise DepthloopError(
            f"{source}: expected a mapping of sections, found {type(params).__name__}"
        )
    try:
        return Params.model_validate(params)
    except ValidationError as error:
        raise DepthloopError(f"{source}: " + "; ".join(_problems(error, params))) from None


def load_params(path: str | Path = PARAMS_FILE) -> Params:
    """Read and validate the params file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise DepthloopError(f"{path}: missing; run from the project root") from None
    except UnicodeDecodeError as error:
        raise DepthloopError(
            f"{path}: not UTF-8 text (byte 0x{error.object[error.start]:02x} at offset "
            f"{error.start}); save it as UTF-8"
        ) from None
    try:
        params = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise DepthloopError(f"{path}: not valid YAML ({_one_line(error)})") from None
    return validate(params, path)


def _one_line(error: yaml.YAMLError) -> str:
    """A YAML error as one line: what is wrong and where (PyYAML's own text spans lines)."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return where + " ".join(problem.split())
