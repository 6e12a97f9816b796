#!/usr/bin/env bash
# Installs example-robot-data (published robots' URDFs) in a venv under
# target/ and writes robot configs for three of them: Franka Panda's arm,
# Talos' left arm and Unitree G1's left arm (7 joints each, tool at the
# last arm link). Prints ILC_BENCH_ROBOTS=… for `cargo bench --bench trac_ik`.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/bench-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
if ! ls "$venv"/lib/python3*/site-packages/cmeel.prefix/share/example-robot-data >/dev/null 2>&1; then
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps example-robot-data==6.0.0
fi
data=$(ls -d "$PWD/$venv"/lib/python3*/site-packages/cmeel.prefix/share/example-robot-data/robots)
out=target/bench-robots
mkdir -p "$out"
write() { # name urdf tip joints...
  local name=$1 urdf=$2 tip=$3; shift 3
  local joints weights
  joints=$(printf '"%s",' "$@"); weights=$(printf '1,%.0s' "$@")
  cat > "$out/$name.toml" <<TOML
urdf = "$urdf"
end_effector_link = "$tip"
controlled_joints = [${joints%,}]
weights = [${weights%,}]
[tool]
xyz = [0.0, 0.0, 0.0]
rpy = [0.0, 0.0, 0.0]
[ik]
tolerance = 1e-5
velocity_limits = "none"
TOML
}
write panda "$data/panda_description/urdf/panda.urdf" panda_link8 \
  panda_joint1 panda_joint2 panda_joint3 panda_joint4 panda_joint5 panda_joint6 panda_joint7
write talos_left_arm "$data/talos_data/robots/talos_reduced.urdf" arm_left_7_link \
  arm_left_1_joint arm_left_2_joint arm_left_3_joint arm_left_4_joint arm_left_5_joint arm_left_6_joint arm_left_7_joint
write g1_left_arm "$data/g1_description/urdf/g1_29dof_rev_1_0.urdf" left_wrist_yaw_link \
  left_shoulder_pitch_joint left_shoulder_roll_joint left_shoulder_yaw_joint left_elbow_joint \
  left_wrist_roll_joint left_wrist_pitch_joint left_wrist_yaw_joint
echo "ILC_BENCH_ROBOTS=$PWD/$out/panda.toml:$PWD/$out/talos_left_arm.toml:$PWD/$out/g1_left_arm.toml"
