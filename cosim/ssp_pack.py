"""Pack the SSP archive: SystemStructure.ssd at the root, FMUs and parameter sets under resources/.

The FMU build calls `pack_ssp` once both FMUs exist:

    pack_ssp("build/uvms_rac.ssp", plant_fmu="build/uvms_plant.fmu",
             controller_fmu="build/rac_controller.fmu")
"""

import zipfile
from pathlib import Path

from .paths import SSP_DIR
from .ssd_write import COMPONENTS


def pack_ssp(dest, *, plant_fmu, controller_fmu, ssp_dir=SSP_DIR, ssd=None):
    """Write the archive `dest` from the .ssd (or the SSD text `ssd`) and .ssv files in `ssp_dir`
    and the two FMUs; the FMUs are stored under the names the SSD gives them, whatever their
    file names."""
    ssp_dir = Path(ssp_dir)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    sources = {"plant": Path(plant_fmu), "controller": Path(controller_fmu)}
    for component, path in sources.items():
        if not path.is_file():
            raise FileNotFoundError(f"{component} FMU {path} does not exist")
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as archive:
        if ssd is None:
            archive.write(ssp_dir / "SystemStructure.ssd", "SystemStructure.ssd")
        else:
            archive.writestr("SystemStructure.ssd", ssd)
        for ssv in sorted(ssp_dir.glob("*.ssv")):
            archive.write(ssv, f"resources/{ssv.name}")
        for component, path in sources.items():
            archive.write(path, COMPONENTS[component])
    return dest
