"""Live-source tests: keep LSL discovery on this machine (set before liblsl first starts)."""

import os
from pathlib import Path

LSL_CFG = Path(__file__).resolve().parents[1] / "fixtures" / "live" / "lsl_api_loopback.cfg"
os.environ.setdefault("LSLAPICFG", str(LSL_CFG))
