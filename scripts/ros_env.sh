# shellcheck shell=bash
# Environment for ROS 2 processes that keeps all traffic on this host.
#
# Usage (bash only):   source "$(dirname "${BASH_SOURCE[0]}")/ros_env.sh"
#
# Sets the same variables as hsv_msgs_py.rosenv.ros_environment():
#   ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST   no multicast, discovery peer 127.0.0.1
#   RMW_IMPLEMENTATION=rmw_fastrtps_cpp
#   FASTRTPS_DEFAULT_PROFILES_FILE            <repo>/src/hsv_msgs_py/hsv_msgs_py/config/fastdds_localhost.xml
#   FASTDDS_DEFAULT_PROFILES_FILE             (same; Fast DDS 3.x name)
#                                             $HSV_FASTDDS_PROFILE overrides the path
#   RCUTILS_COLORIZED_OUTPUT=0, PYTHONUNBUFFERED=1
#   ROS_DOMAIN_ID                             kept if already set, else reserved (below)
# and unsets ROS_STATIC_PEERS, ROS_DISCOVERY_SERVER, ROS_LOCALHOST_ONLY and
# FASTDDS_BUILTIN_TRANSPORTS, which could widen discovery or bypass the profile.
#
# Domain id: if ROS_DOMAIN_ID is unset, the first free id in 1..100, starting at
# ($$ % 100) + 1, is reserved with the same lock files as
# hsv_msgs_py.rosenv.allocate_domain_id(): an exclusive flock on
# /tmp/hsv_domain_locks/<id>.lock held by a descriptor of this shell. Children
# started from the shell inherit the descriptor, so the id stays reserved while
# any of them runs. Without flock(1) the id is just ($$ % 100) + 1.

if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
    echo "ros_env.sh must be sourced, not executed: source ${BASH_SOURCE[0]}" >&2
    exit 1
fi

_hsv_repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_hsv_profile="${HSV_FASTDDS_PROFILE:-${_hsv_repo_root}/src/hsv_msgs_py/hsv_msgs_py/config/fastdds_localhost.xml}"
if [[ ! -f "${_hsv_profile}" ]]; then
    echo "ros_env.sh: Fast DDS profile not found: ${_hsv_profile}" >&2
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export FASTRTPS_DEFAULT_PROFILES_FILE="${_hsv_profile}"
export FASTDDS_DEFAULT_PROFILES_FILE="${_hsv_profile}"
export RCUTILS_COLORIZED_OUTPUT=0
export PYTHONUNBUFFERED=1
unset ROS_STATIC_PEERS ROS_DISCOVERY_SERVER ROS_LOCALHOST_ONLY FASTDDS_BUILTIN_TRANSPORTS

if [[ -z "${ROS_DOMAIN_ID:-}" ]]; then
    _hsv_first=$(( $$ % 100 + 1 ))
    if command -v flock >/dev/null && mkdir -p /tmp/hsv_domain_locks; then
        for _hsv_offset in $(seq 0 99); do
            _hsv_id=$(( (_hsv_first - 1 + _hsv_offset) % 100 + 1 ))
            exec {_hsv_fd}>>"/tmp/hsv_domain_locks/${_hsv_id}.lock"
            if flock --exclusive --nonblock "${_hsv_fd}"; then
                export ROS_DOMAIN_ID="${_hsv_id}"
                HSV_DOMAIN_LOCK_FD="${_hsv_fd}"  # close it to release the id early
                break
            fi
            exec {_hsv_fd}>&-
        done
        if [[ -z "${ROS_DOMAIN_ID:-}" ]]; then
            echo "ros_env.sh: all domain ids 1..100 are reserved in /tmp/hsv_domain_locks" >&2
        fi
    else
        export ROS_DOMAIN_ID="${_hsv_first}"
    fi
fi

unset _hsv_repo_root _hsv_profile _hsv_first _hsv_offset _hsv_id _hsv_fd
