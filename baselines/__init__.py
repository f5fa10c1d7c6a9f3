"""The baselines APF-LOS, DWA-LOS and VO-LOS (Section 3.4) and CBF-LOS (issue 21) on the shared
mission and LOS protocol, each also with the proposed method's navigation stack (``nav``)."""

from mjlos.baselines.apf import APFConfig
from mjlos.baselines.cbf import CBFConfig
from mjlos.baselines.dwa import DWAConfig
from mjlos.baselines.vo import VOConfig

CONFIGS = (
    APFConfig,
    DWAConfig,
    VOConfig,
    CBFConfig,
)  # each declared with mjlos.core.declare.setting
