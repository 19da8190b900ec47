"""The granular layer in three dimensions, on LAMMPS (issue 20; ``docs/layer-3d.md``).

Needs the optional extra ``dynsys[lammps]`` (the lammps and mpich wheels); without it
every entry point fails with one line naming the extra.

=========================  ==============================================================
:class:`LayerSpec`         N spheres, restitution, friction, contact law and stiffness, box
:func:`run_layer`          settle, drive, measure on K ranks; checkpoints, resume, bounds
:class:`LammpsRun`         what one run measured (SI)
=========================  ==============================================================
"""

from dynsys.layer.lammps.spec import LayerSpec
from dynsys.layer.lammps.runner import LammpsRun, run_layer

__all__ = ["LayerSpec", "run_layer", "LammpsRun"]
