# shellcheck shell=bash
# Environment for ROS 2 processes that keeps all traffic, and every socket, on this host.
#
# Usage (bash only):   source "$(dirname "${BASH_SOURCE[0]}")/ros_env.sh"
#
# Sets exactly what hsv_bringup.rosenv.ros_environment() sets (it evaluates that module's
# ros_variables, printed by `python -m hsv_bringup.rosenv`):
#   ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT  rmw_fastrtps leaves the participant to the profile
#   RMW_IMPLEMENTATION=rmw_fastrtps_cpp
#   FASTRTPS_DEFAULT_PROFILES_FILE            <repo>/src/hsv_bringup/hsv_bringup/config/fastdds_localhost.xml
#   FASTDDS_DEFAULT_PROFILES_FILE             (same; Fast DDS 3.x name)
#                                             $HSV_FASTDDS_PROFILE overrides the path
#   RCUTILS_COLORIZED_OUTPUT=0, PYTHONUNBUFFERED=1
#   ROS_DOMAIN_ID                             kept as it is (see below)
# and unsets ROS_STATIC_PEERS, ROS_DISCOVERY_SERVER, ROS_LOCALHOST_ONLY and
# FASTDDS_BUILTIN_TRANSPORTS, which could widen discovery or bypass the profile. The profile
# binds every DDS socket to 127.0.0.1 (shared memory carries the data).
#
# HSV_DDS_INTERFACE=<IPv4 address of this host> opts in to DDS on that interface too (several
# hosts): a generated profile, ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, ROS_STATIC_PEERS kept (see
# README, Network). A bad value is one error line and `return 2` (exit 2 in the scripts).
#
# ROS_DOMAIN_ID is left as it is: every tool takes --domain-id, else $ROS_DOMAIN_ID, else its
# own rule (hsv-run reserves a free id for its graph, hsv-replay joins ROS's default domain 0);
# hsv_bringup.rosenv.choose_domain is that rule.

if [[ "${BASH_SOURCE[0]}" == "$0" ]]; then
    echo "ros_env.sh must be sourced, not executed: source ${BASH_SOURCE[0]}" >&2
    exit 1
fi

_hsv_repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_hsv_python="${_hsv_repo_root}/.venv/bin/python"
[[ -x "${_hsv_python}" ]] || _hsv_python=python3
# rosenv (and the hsv_bringup package it is in) is standard-library only at import time: it
# runs from the source tree with any Python 3.
# SIGINT is ignored in the subshell: a Ctrl-C meanwhile is the caller's (its trap or its
# default action), never a traceback from this helper.
if _hsv_exports="$(trap '' INT; PYTHONPATH="${_hsv_repo_root}/src/hsv_bringup" \
                   "${_hsv_python}" -m hsv_bringup.rosenv)"; then
    eval "${_hsv_exports}"
    unset _hsv_repo_root _hsv_python _hsv_exports
else
    unset _hsv_repo_root _hsv_python _hsv_exports
    return 2
fi
