"""Small synthetic MVNX documents following the published schema (MVNX version 4).

Only the fields :mod:`ergocap.io.mvnx` relies on are filled in, with the structure of
real MVN exports: ``<mvnx version="4">`` in the ``http://www.xsens.com/mvn/mvnx``
namespace, ``<subject frameRate=…>`` with ``<segments>``, ``<sensors>`` and
``<frames>``; three calibration frames (``identity``, ``tpose``, ``tpose-isb``) with
``time="0"``, then ``type="normal"`` frames with ``time`` (ms), ``index``,
``<orientation>`` (4 per segment), ``<position>`` (3 per segment) and
``<sensorOrientation>`` (4 per sensor).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NS = "http://www.xsens.com/mvn/mvnx"


def _nums(a: np.ndarray) -> str:
    return " ".join(f"{v:.9f}" for v in np.ravel(a))


def make_mvnx(
    path: Path,
    seg_quat: np.ndarray,
    seg_pos: np.ndarray,
    sensor_quat: np.ndarray,
    segments: list[str],
    sensors: list[str],
    frame_rate: int = 60,
    indices: list[int] | None = None,
    namespace: bool = True,
) -> Path:
    """Write an MVNX file; ``indices`` gives each data frame's index (a jump is a gap)."""
    n = seg_quat.shape[0]
    idx = list(range(n)) if indices is None else indices
    dt_ms = 1000.0 / frame_rate
    xmlns = f' xmlns="{NS}"' if namespace else ""
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<mvnx{xmlns} version="4">',
        '\t<mvn version="2019.0.0" build="synthetic"/>',
        "\t<comment></comment>",
        f'\t<subject label="test" torsoColor="#e96417" frameRate="{frame_rate}" segmentCount="{len(segments)}" '
        'recDate="" originalFilename="" configuration="FullBody" userScenario="singleLevel">',
        "\t\t<comment></comment>",
        "\t\t<segments>",
    ]
    for i, s in enumerate(segments, 1):
        out += [f'\t\t\t<segment label="{s}" id="{i}">', "\t\t\t\t<points>",
                '\t\t\t\t\t<point label="pOrigin"><pos_b>0 0 0</pos_b></point>', "\t\t\t\t</points>", "\t\t\t</segment>"]
    out += ["\t\t</segments>", "\t\t<sensors>"] + [f'\t\t\t<sensor label="{s}"/>' for s in sensors] + ["\t\t</sensors>"]
    out.append(f'\t\t<frames segmentCount="{len(segments)}" sensorCount="{len(sensors)}" jointCount="0">')
    ident = np.tile([1.0, 0, 0, 0], len(segments))
    for kind in ("identity", "tpose", "tpose-isb"):
        out += [f'\t\t\t<frame time="0" tc="00:00:00:00" ms="0" type="{kind}">',
                f"\t\t\t\t<orientation>{_nums(ident)}</orientation>",
                f"\t\t\t\t<position>{_nums(np.zeros(3 * len(segments)))}</position>", "\t\t\t</frame>"]
    for i in range(n):
        t = int(round(idx[i] * dt_ms))
        out += [
            f'\t\t\t<frame time="{t}" index="{idx[i]}" tc="00:00:00:00" ms="{1542082631842 + t}" type="normal">',
            f"\t\t\t\t<orientation>{_nums(seg_quat[i])}</orientation>",
            f"\t\t\t\t<position>{_nums(seg_pos[i])}</position>",
            f"\t\t\t\t<sensorOrientation>{_nums(sensor_quat[i])}</sensorOrientation>",
            "\t\t\t</frame>",
        ]
    out += ["\t\t</frames>", "\t</subject>", '\t<securityCode code="KeyCode"/>', "</mvnx>"]
    path.write_text("\n".join(out) + "\n")
    return path
