# The steps the vcan guest runs (sourced by init.sh; `step NAME CMD...`
# writes /results/NAME.log and a `step NAME rc=N` marker). The host checks
# the results afterwards (tests/tests/vcan_guest.rs).
EV=/headway/data/ngsim-i80/zhu2020-test/events.csv.gz
BLOB=/headway/policy.hwp
# The bus-level faults of the matrix: loss, delay, duplicates, silence.
FAULTS=drop_one_radar,drop_one_ego,drop_10pct_both,delay_1_cycle_radar,delay_1_cycle_both,delay_3_cycles_radar,duplicate_both,silence_radar,silence_ego
# (1) The SocketCAN bus tests, one at a time (they share vcan0).
step socketcan-test /headway/socketcan-test --test-threads=1
# (2) The closed loop on vcan0 with the native ECU, and the same events on
# the socketcand bus; a candump log of vcan0 comes back in bus.log.
step run-socketcan /headway/hil-sim run --ecu native --bus socketcan:vcan0 --events $EV --limit 4 --blob $BLOB --out /results/run-socketcan
step run-socketcand /headway/hil-sim run --ecu native --events $EV --limit 4 --blob $BLOB --out /results/run-socketcand
# (3) The bus-level faults on vcan0 and on socketcand.
step faults-socketcan /headway/hil-sim faults --ecu native --bus socketcan:vcan0 --events $EV --sample 2 --blob $BLOB --only $FAULTS --out /results/faults-socketcan
step faults-socketcand /headway/hil-sim faults --ecu native --events $EV --sample 2 --blob $BLOB --only $FAULTS --out /results/faults-socketcand
