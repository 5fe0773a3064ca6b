#!/usr/bin/env bash
# Download (here, where pip reaches an index) the wheels the GPU image lacks, into .whl/
# (ignored by git; carried by the device tool): MuJoCo, MJX, the Fetch robot model and what they need beyond the
# image's packages.  Python 3.12, x86_64, as on the device machines (device README).
set -eu
grep -qx '/.whl/' .git/info/exclude 2>/dev/null || echo /.whl/ >> .git/info/exclude
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64 \
  --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d .whl \
  mujoco==4.1.0 mujoco-core==4.1.0 mujoco-studio==4.1.0 mujoco-mjx==4.1.0 glfw pyopengl trimesh tensorboardX \
  gymnasium-robotics==1.4.2 \
  arch==7.2.0 pandas==2.3.3  # the Fetch tasks read gymnasium-robotics' robot model; rliable needs arch, arch pandas < 3
python3 -m pip wheel -q --no-deps rliable==1.2.0 -w .whl  # the sweep summary's IQM (PyPI has no wheel of it)
du -sh .whl
