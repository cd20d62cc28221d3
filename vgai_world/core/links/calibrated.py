"""The built-in link models calibrated against ns-3, one shipped file per profile
(``calibrations/<profile>.json``, written by ``vgai radio compare --profile P --ship``).

``--link-model calibrated:wifi`` flies the built-in path loss and medium with the parameters
fitted to ns-3's 802.11a profile (``calibrated:wifi-csma``: with the carrier-sense medium);
items after it override single fields, as in ``calibrated:wifi,pathloss.tx_power_dbm=0``.
A file holds the fitted ``link_model`` section, what it was fitted to, the command, and the
RMSE of the delivery ratio it reached.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vgai_world.core.fields import ConfigError

PROFILES = ("wifi", "lrwpan", "wifi-csma", "lrwpan-csma")
"""One file per ns-3 profile and built-in medium: slotted ALOHA (the profile's name) or carrier
sense with queues (``-csma``)."""


def calibration_path(profile: str) -> Path:
    """Where profile's shipped calibration lives (in the package)."""
    if profile not in PROFILES:
        raise ConfigError(f"calibrated:{profile}: use one of {', '.join(PROFILES)}")
    return Path(__file__).with_name("calibrations") / f"{profile}.json"


def calibrated_link_model(profile: str) -> dict[str, Any]:
    """The ``link_model`` dict of the shipped calibration for ``profile``."""
    path = calibration_path(profile)
    try:
        doc = json.loads(path.read_text())
        return doc["link_model"]
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"calibrated:{profile}: cannot read {path} ({e}); write it with "
                          f"`vgai radio compare --profile {profile} --ship`") from None
