#!/bin/sh
# Regenerate the shipped controllers (hybridauv/control/data) by the gain procedure and their
# design reports (docs/design/<vehicle>/): `hybridauv design` for every shipped vehicle form
# that has its own controllers. Run from the repository root with the venv active.
set -e
for vehicle in oid1 remus100 nps_auv2 remus100_matrix nps_auv2_mss; do
    hybridauv design "$vehicle" --out "docs/design/$vehicle" --accept-failures > "docs/design/$vehicle/design_table.txt" 2>&1 || true
    mv docs/design/"$vehicle"/*_"$vehicle".toml hybridauv/control/data/
done
