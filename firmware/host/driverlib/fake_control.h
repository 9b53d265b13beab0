/* fake_control.h: what the host test bench (sim/firmware.py) does to the fake driverlib:
 * the analog world in, the ePWM's gate out, and the log of configuration calls. */
#ifndef PEC_FAKE_CONTROL_H
#define PEC_FAKE_CONTROL_H

#include <stdint.h>

void fake_reset(double vdda);                  /* power-on: registers cleared, log emptied */
/* the code each ADC would convert on input adcin (module 0..3 = A..D) at the next SOC */
void fake_set_input_code(uint16_t module, uint16_t adcin, uint16_t code);
/* the instantaneous peak voltage on an analog pin over the last period (the CMPSS inputs) */
void fake_set_pin_peak(uint16_t module, uint16_t adcin, double volts);
/* TBCTR = 0: shadow loads, SOCs, conversions; returns 1 when the ADC interrupt would fire */
int16_t fake_period_start(void);
int16_t fake_dispatch(void);                   /* run the registered ISR if the PIE lets it through */
/* the ePWM's output for this period: CMPA, AQCTLA, and whether a trip holds it low */
void fake_gate(uint16_t *cmpa, uint16_t *aq, int16_t *tripped);
/* the CMPA and AQCTLA shadow registers: what loads at the next TBCTR = 0 (the bench uses them
 * to hold an ISR's writes back until the instant its audited run time would have ended) */
void fake_shadow(uint16_t *cmpa, uint16_t *aq);
void fake_set_shadow(uint16_t cmpa, uint16_t aq);
uint16_t fake_tz_flags(void);
/* switching periods per control period as the firmware set the ePWMs up (0: a set-up the
 * bench cannot run; fake_driverlib.c says which) */
uint16_t fake_pwm_periods(void);
/* SOC n (1..6) of ADC module: the tick of this period at which its trigger fired (CMPC or CMPD
 * of the ePWM that triggers it, as loaded at TBCTR = 0), or 0xFFFF when it did not fire; and
 * its conversion result, which the bench sets from the plant's sample at that tick */
uint16_t fake_soc_tick(uint16_t module, uint16_t soc);
uint16_t fake_soc_channel(uint16_t module, uint16_t soc);
void fake_set_soc_result(uint16_t module, uint16_t soc, uint16_t code);
const char *fake_log(void);                    /* one line per configuration call */

#endif /* PEC_FAKE_CONTROL_H */
