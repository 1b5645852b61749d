"""The study server's limits, in one place the command line can read without starlette."""

KEEP_ALIVE_S = 5  # an idle kept-alive connection is closed after this (uvicorn's default, said)
HEADER_BYTES = 16 * 1024  # cap on a request's headers (h11's default, said)
HEADER_TIMEOUT_S = 10.0  # s from connecting, or from the last response, to a request's full headers
BODY_TIMEOUT_S = 10.0  # s from the headers to the end of a body (at most 4 KB: a trickle is refused)
