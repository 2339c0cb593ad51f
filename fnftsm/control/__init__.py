"""Controllers: sliding surfaces, reaching laws, observers, the paper's methods and baselines."""

from fnftsm.control.baselines import ComputedTorque, boundary_layer_smc
from fnftsm.control.controller import Controller, SlidingModeController
from fnftsm.control.methods import FOMCON_BAND, method1, method2, method3, stable_upper_corner
from fnftsm.control.observers import (
    DisturbanceObserver,
    InverseInertiaObserver,
    MomentumObserver,
    NullObserver,
    make_observer,
)
from fnftsm.control.reaching import BoundaryLayer, NullReaching, PowerRate, ReachingLaw, SuperTwisting
from fnftsm.control.surfaces import FractionalNFTSMSurface, LinearSurface, NFTSMSurface, PDSurface, SlidingSurface

__all__ = [
    "FOMCON_BAND",
    "BoundaryLayer",
    "ComputedTorque",
    "Controller",
    "DisturbanceObserver",
    "FractionalNFTSMSurface",
    "InverseInertiaObserver",
    "LinearSurface",
    "MomentumObserver",
    "NFTSMSurface",
    "NullObserver",
    "NullReaching",
    "PDSurface",
    "PowerRate",
    "ReachingLaw",
    "SlidingModeController",
    "SlidingSurface",
    "SuperTwisting",
    "boundary_layer_smc",
    "make_observer",
    "method1",
    "method2",
    "method3",
    "stable_upper_corner",
]
