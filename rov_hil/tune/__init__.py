"""`hil tune`: the onboard autopilot's parameters searched on the (diagnosed) model.

The search space and the parameter table (space), the parameter file MAVProxy loads
(paramfile), the robust draws (draws), the flights a candidate is judged on (flights), the
objective and its constraint (objective), the optimiser and its resumable journal (search,
journal), the report (report) and the upload over the link (upload). Imports the library
rooms, the campaign engine and the vehicle's parameter table (rov_hil.firmware_sim.board_params).
"""
