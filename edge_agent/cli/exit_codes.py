"""The exit codes of every program of the product, one table (README.md, "Exit codes")."""

EXIT_OK = 0  # done
EXIT_RUNTIME = 1  # a program could not run: no router, port in use, the BMS does not answer;
#                   certify: a condition fails; the launcher: an agent failed
EXIT_USAGE = 2  # bad input: arguments, campus file, point list, policy (one line, the field)
EXIT_INFEASIBLE = 3  # a commitment above the feasibility ceiling
EXIT_REFUSED = 4  # not confirmed, nothing to change, an event that cannot be answered now
EXIT_NO_CAMPUS = 5  # a console command cannot reach the campus (no router, no leader state)
EXIT_NO_ACK = 6  # a plan was published but the leader did not confirm it
EXIT_PROBLEMS = 7  # status --check: the campus has problems (one line each)
EXIT_INTERRUPTED = 130  # stopped by Ctrl-C or SIGTERM before the end (the launcher)
