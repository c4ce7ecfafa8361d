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
#   ROS_DOMAIN_ID                             kept as it is (see below)
# and unsets ROS_STATIC_PEERS, ROS_DISCOVERY_SERVER, ROS_LOCALHOST_ONLY and
# FASTDDS_BUILTIN_TRANSPORTS, which could widen discovery or bypass the profile.
#
# ROS_DOMAIN_ID is left as it is: every tool takes --domain-id, else $ROS_DOMAIN_ID, else its
# own rule (hsv-run reserves a free id for its graph, hsv-replay joins ROS's default domain 0);
# hsv_msgs_py.rosenv.choose_domain is that rule.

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

unset _hsv_repo_root _hsv_profile
