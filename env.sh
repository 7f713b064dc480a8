# Source this file (`source env.sh`) to get a shell with the gait workspace on it.
# - activates .venv (the pip-only ROS 2 Jazzy) when there is no apt-installed ROS 2 sourced already;
# - sets AMENT_PREFIX_PATH, sources install/setup.bash, localhost-only discovery;
# - puts a `ros2` stand-in (ros2 run only) on PATH where no real ros2cli exists.
_gait_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [ -z "${ROS_DISTRO:-}" ] && [ -f "$_gait_root/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$_gait_root/.venv/bin/activate"
  case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
  esac
  export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
fi
if [ -f "$_gait_root/install/setup.bash" ]; then
  # install/setup.bash is not `set -u` safe
  case $- in *u*) _gait_u=1 ;; *) _gait_u= ;; esac
  set +u
  # shellcheck disable=SC1091
  . "$_gait_root/install/setup.bash"
  if [ -n "$_gait_u" ]; then set -u; fi
  unset _gait_u
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export GAIT_ROOT="$_gait_root"
if ! command -v ros2 >/dev/null 2>&1 || [ "$(command -v ros2)" = "$_gait_root/tools/bin/ros2" ]; then
  case ":$PATH:" in
    *":$_gait_root/tools/bin:"*) ;;
    *) export PATH="$PATH:$_gait_root/tools/bin" ;;
  esac
fi
unset _gait_root
