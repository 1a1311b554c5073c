"""The perception.json document: what the project's stack finds in one stereo capture.

One builder serves `chameleon perceive` (which writes it, with its schema and model) and
`chameleon validate` (which scores it against the truth; any stack it scores returns the
same ``cameras`` / ``stereo`` layout)::

    {"cameras": {side: Detection.to_json()}, "stereo": StereoResult.to_json()}

Bearings are from each camera's optical centre in the robot's axes (azimuth right +,
elevation up +, degrees); the stereo range (m) is from the midpoint of the two optical
centres, and ``stereo`` is present only when both eyes see the target.
"""

from __future__ import annotations

from typing import Any

from hw.interface import Frame

SCHEMA = "chameleon.perception/1"


class ProjectPerception:
    """The project's stack (`perception.pipeline.Perception` with `model`, by default the
    packaged target model) as a callable from frames to the perception.json layout: the
    signature `chameleon validate --perception` calls."""

    def __init__(self, model=None):
        from perception.pipeline import Perception

        self.perception = Perception(model=model)

    def __call__(self, frames: dict[str, Frame]) -> dict[str, Any]:
        """{"cameras": {side: detection}, "stereo": ... (when both eyes see the target)}."""
        dets = {side: self.perception.detect(f) for side, f in frames.items()}
        doc: dict[str, Any] = {"cameras": {side: d.to_json() for side, d in dets.items()}}
        if "left" in dets and "right" in dets:
            st = self.perception.stereo(
                frames["left"], dets["left"], frames["right"], dets["right"]
            )
            if st is not None:
                doc["stereo"] = st.to_json()
        return doc
