"""The baselines APF-LOS, DWA-LOS and VO-LOS (Section 3.4) on the shared mission and LOS protocol."""

from mjlos.baselines.apf import APFConfig
from mjlos.baselines.dwa import DWAConfig
from mjlos.baselines.vo import VOConfig

CONFIGS = (APFConfig, DWAConfig, VOConfig)  # each declared with mjlos.core.declare.setting
