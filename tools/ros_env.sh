# shellcheck shell=bash
# Source this file (bash) to get everything a process running hybrid-em ROS nodes needs:
#
#   source tools/ros_env.sh                  # from anywhere; paths are resolved from this file
#   source tools/ros_env.sh --no-workspace   # underlay only, no install/setup.bash (for colcon build)
#
# - With an apt ROS already sourced (ROS_DISTRO set, AMENT_PREFIX_PATH not inside .venv) that ROS
#   is used as is, and .venv (the core library, pytest) is activated on top of it if present.
#   Otherwise .venv (PyPI ROS wheels, made by `make venv`) is activated and AMENT_PREFIX_PATH is set
#   to it, which must come before both `colcon build` and sourcing install/setup.bash.
# - install/setup.bash (the colcon workspace, made by `make build`) is sourced if present.
# - DDS is confined to this machine's loopback: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST plus the
#   Fast DDS profile tools/dds/fastdds_loopback.xml, with rmw_fastrtps_cpp unless
#   RMW_IMPLEMENTATION is already set. Both loopback settings are always forced.
# - ROS_DOMAIN_ID is a random 1..100 unless already set, so concurrent runs do not see each other.
#   Export the same ROS_DOMAIN_ID in two shells before sourcing to make them talk to each other.
# Returns non-zero (and changes nothing further) if the needed .venv is missing.

_hybrid_em_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_hybrid_em_workspace=1
[[ "${1:-}" == "--no-workspace" ]] && _hybrid_em_workspace=0

if [[ -n "${ROS_DISTRO:-}" && "${AMENT_PREFIX_PATH:-}" != *"${_hybrid_em_root}/.venv"* ]]; then
    # An apt (or other) ROS is sourced: keep it; .venv only for the Python side, and not for the
    # build, whose Python must be the one that ROS was built for.
    if [[ ${_hybrid_em_workspace} -eq 1 && -f "${_hybrid_em_root}/.venv/bin/activate" \
          && "${VIRTUAL_ENV:-}" != "${_hybrid_em_root}/.venv" ]]; then
        # shellcheck disable=SC1091
        source "${_hybrid_em_root}/.venv/bin/activate"
    fi
else
    if [[ ! -f "${_hybrid_em_root}/.venv/bin/activate" ]]; then
        echo "tools/ros_env.sh: ${_hybrid_em_root}/.venv is missing; run 'make venv'" >&2
        unset _hybrid_em_root _hybrid_em_workspace
        return 1
    fi
    if [[ "${VIRTUAL_ENV:-}" != "${_hybrid_em_root}/.venv" ]]; then
        # shellcheck disable=SC1091
        source "${_hybrid_em_root}/.venv/bin/activate"
    fi
    export AMENT_PREFIX_PATH="${VIRTUAL_ENV}"
fi

if [[ ${_hybrid_em_workspace} -eq 1 && -f "${_hybrid_em_root}/install/setup.bash" ]]; then
    # colcon's setup scripts read unset variables: do not let a caller's `set -u` trip on them.
    _hybrid_em_nounset="$(set +o | grep -w nounset)"
    set +u
    # shellcheck disable=SC1091
    source "${_hybrid_em_root}/install/setup.bash"
    eval "${_hybrid_em_nounset}"
    unset _hybrid_em_nounset
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE="${_hybrid_em_root}/tools/dds/fastdds_loopback.xml"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( RANDOM % 100 + 1 ))}"

unset _hybrid_em_root _hybrid_em_workspace
