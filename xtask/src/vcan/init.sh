#!/bin/busybox sh
# /init of the vcan guest that `cargo xtask vcan` packs (xtask/src/vcan/):
# load the CAN modules, bring vcan0 up, run the steps of /headway/steps.sh,
# send /results back as base64 on the second serial port (ttyS1) between
# clear markers, power off. Every line on ttyS1 starts with HEADWAY-VCAN
# except the base64 block; ttyS0 is the console (the guest log).
export PATH=/bin
/bin/busybox --install -s /bin
mount -t devtmpfs dev /dev
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t tmpfs tmp /tmp
R=/dev/ttyS1
up() { cut -d' ' -f1 /proc/uptime; }
mark() { echo "HEADWAY-VCAN $*" > $R; echo "headway-vcan: $*"; }
mark "boot uptime=$(up) kernel=$(uname -r)"
for m in can can-raw can-dev vcan; do
    insmod /lib/modules/$m.ko || mark "insmod $m failed"
done
# Loopback: the socketcand bus of the comparison runs is a TCP server on it.
ip link set lo up
if ip link add dev vcan0 type vcan && ip link set up vcan0; then
    ip link show vcan0
else
    mark "vcan0 not created"
fi
# Room for the bus logger's socket (hil_sim asks for 4 MiB).
echo 4194304 > /proc/sys/net/core/rmem_max
mkdir -p /results
export HEADWAY_VCAN_REQUIRED=1 HEADWAY_DATA=/headway/data
step() {
    name=$1
    shift
    t=$(up)
    echo "headway-vcan: \$ $*"
    "$@" > /results/$name.log 2>&1
    rc=$?
    cat /results/$name.log
    mark "step $name rc=$rc start=$t end=$(up)"
}
. /headway/steps.sh
cd /results && tar -czf /tmp/results.tar.gz .
mark "results-begin"
base64 /tmp/results.tar.gz > $R
mark "results-end"
mark "done uptime=$(up)"
poweroff -f
