// The parameter protocol: PARAM_REQUEST_LIST (a stream that fills the line's spare room),
// PARAM_REQUEST_READ, PARAM_SET (refused in words, the value unchanged and echoed), and
// the board's own figures behind the read-only parameters.
#pragma once
#include <stdint.h>

#include "mav.h"

void param_set_msg(const mavlink_param_set_t &p);
void param_read_msg(const mavlink_param_request_read_t &p);
void param_stream_start();
bool param_stream_pending();
void param_stream_send_next();
void send_param(uint16_t index);
