/* fake_driverlib.c: the host fake of the driverlib subset in driverlib.h (see there). */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "device.h"
#include "fake_control.h"

#define N_ADC 4
#define N_CMPSS 8
#define LOG_SIZE 16384

typedef struct {
    uint16_t tbprd, counter_mode, running;
    uint16_t cmpa, cmpa_shadow, cmpa_shadow_on_zero;
    uint16_t aq, aq_shadow, aq_shadow_on_zero;
    uint16_t soca_source, soca_enabled, soca_prescale;
    uint16_t socb_source, socb_enabled, socb_prescale;
    uint16_t cmpc, cmpc_shadow, cmpc_shadow_on_zero;
    uint16_t cmpd, cmpd_shadow, cmpd_shadow_on_zero;
    uint16_t tz_action_a, tz_flags, tzsel, dcah_input, dca1_condition;
    uint16_t cmpa_shadow_on_sync, aq_shadow_on_sync;   /* shadow loads on the SYNC event only */
    uint16_t phase_load, phase, sync_out_zero;        /* SYNCI loads TBPHS; SYNCO at TBCTR = 0 */
} Epwm;

#define N_XSOC 7                  /* SOC1..6: the health monitor's instants (index 0 unused) */

typedef struct {
    uint16_t soc_trigger, soc_channel, soc_acqps, soc_configured;
    uint16_t result;
    uint16_t xsoc_trigger[N_XSOC], xsoc_channel[N_XSOC], xsoc_acqps[N_XSOC], xsoc_configured[N_XSOC];
    uint16_t xresult[N_XSOC];
    uint16_t int_source, int_enabled, int_flag, powered;
} Adc;

typedef struct {
    uint16_t enabled, dac_high, configured;
} Cmpss;

static struct {
    double vdda;
    Epwm epwm;
    Epwm aux[4];                 /* ePWM2-5: time bases counting with ePWM1's (TBCLKSYNC) */
    uint32_t gate_pin;           /* the pin mux of the gate: GPIO0 = EPWM1A, or GPIO2 = EPWM2A */
    Adc adc[N_ADC];
    Cmpss cmpss[N_CMPSS];
    uint16_t input_code[N_ADC][16];
    double pin_peak[N_ADC][16];
    uint32_t trip4_mux_enabled, trip4_mux_config;      /* one config per mux, bits = which CMPSS CTRIPH */
    uint32_t ipc[2];                                    /* [0]: CPU1 -> CPU2 flags, [1]: CPU2 -> CPU1 */
    void (*handler)(void);
    uint32_t handler_int, int_enabled;
    int16_t pie_ack_pending, eint;
    uint32_t timer;
    char log[LOG_SIZE];
    size_t log_len;
} F;

static void log_call(const char *name, int n, ...)
{
    va_list ap;
    int k;
    int w = snprintf(F.log + F.log_len, LOG_SIZE - F.log_len, "%s", name);
    if (w > 0) {
        F.log_len += (size_t)w;
    }
    va_start(ap, n);
    for (k = 0; k < n && F.log_len < LOG_SIZE; ++k) {
        w = snprintf(F.log + F.log_len, LOG_SIZE - F.log_len, " %lu", (unsigned long)va_arg(ap, uint32_t));
        if (w > 0) {
            F.log_len += (size_t)w;
        }
    }
    va_end(ap);
    if (F.log_len + 1 < LOG_SIZE) {
        F.log[F.log_len++] = '\n';
        F.log[F.log_len] = '\0';
    }
}

static int adc_index(uint32_t base)
{
    switch (base) {
    case ADCA_BASE: case ADCARESULT_BASE: return 0;
    case ADCB_BASE: case ADCBRESULT_BASE: return 1;
    case ADCC_BASE: case ADCCRESULT_BASE: return 2;
    case ADCD_BASE: case ADCDRESULT_BASE: return 3;
    default: return -1;
    }
}

static int cmpss_index(uint32_t base)
{
    if (base < CMPSS1_BASE || base > CMPSS8_BASE || (base - CMPSS1_BASE) % 0x20U != 0U) {
        return -1;
    }
    return (int)((base - CMPSS1_BASE) / 0x20U);
}

static Epwm *epwm(uint32_t base)
{
    switch (base) {
    case EPWM1_BASE: return &F.epwm;
    case EPWM2_BASE: return &F.aux[0];
    case EPWM3_BASE: return &F.aux[1];
    case EPWM4_BASE: return &F.aux[2];
    case EPWM5_BASE: return &F.aux[3];
    default: return NULL;
    }
}

/* the module that drives the gate: the one the pin mux connects (none: the gate stays low) */
static Epwm *gate(void)
{
    switch (F.gate_pin) {
    case GPIO_0_EPWM1A: return &F.epwm;
    case GPIO_2_EPWM2A: return &F.aux[0];
    default: return NULL;
    }
}

/* switching periods per ISR: ePWM1's period (its SOCA at TBCTR = 0 samples, once per
 * control period) over the gate module's, where the gate is ePWM2 up-counting, phase-loaded
 * (TBPHS = 0) by ePWM1's SYNCO at zero, its CMPA and AQCTLA loaded on that SYNC only; 1 where
 * ePWM1 drives the gate itself; 0 where neither holds (the gate's loads would then land inside
 * a control period, which the bench cannot model) */
uint16_t fake_pwm_periods(void)
{
    const Epwm *g = gate();
    const uint32_t p1 = (uint32_t)F.epwm.tbprd + 1U;
    uint32_t pg;
    if (g == &F.epwm) {
        return 1U;
    }
    if (g == NULL || !g->phase_load || g->phase != 0U || !F.epwm.sync_out_zero || !g->cmpa_shadow_on_sync
            || !g->aq_shadow_on_sync || g->counter_mode != (uint16_t)EPWM_COUNTER_MODE_UP) {
        return 0U;
    }
    pg = (uint32_t)g->tbprd + 1U;
    return (uint16_t)((p1 % pg == 0U && p1 / pg > 1U) ? p1 / pg : 0U);
}

static void shadow_loads(Epwm *e)
{
    if (e->cmpa_shadow_on_zero) {
        e->cmpa = e->cmpa_shadow;
    }
    if (e->aq_shadow_on_zero) {
        e->aq = e->aq_shadow;
    }
    if (e->cmpc_shadow_on_zero) {
        e->cmpc = e->cmpc_shadow;
    }
    if (e->cmpd_shadow_on_zero) {
        e->cmpd = e->cmpd_shadow;
    }
}

/* the tick of this period at which an ePWM's SOC (0: A, 1: B) fires, 0xFFFF for never: a
 * compare event in up-count fires when TBCTR reaches the value, so never above TBPRD */
static uint16_t soc_tick(const Epwm *e, int which)
{
    const uint16_t src = which ? e->socb_source : e->soca_source;
    const uint16_t on = which ? e->socb_enabled : e->soca_enabled;
    const uint16_t pre = which ? e->socb_prescale : e->soca_prescale;
    uint16_t t = 0xFFFFU;
    if (!on || pre != 1U || !F.epwm.running || e->counter_mode != (uint16_t)EPWM_COUNTER_MODE_UP
            || e->tbprd != F.epwm.tbprd) {
        return 0xFFFFU;
    }
    switch (src) {
    case EPWM_SOC_TBCTR_ZERO: t = 0U; break;
    case EPWM_SOC_TBCTR_U_CMPA: t = e->cmpa; break;
    case EPWM_SOC_TBCTR_U_CMPC: t = e->cmpc; break;
    case EPWM_SOC_TBCTR_U_CMPD: t = e->cmpd; break;
    default: break;
    }
    return (t <= e->tbprd) ? t : 0xFFFFU;
}

uint16_t fake_soc_tick(uint16_t module, uint16_t soc)
{
    const Adc *a;
    if (module >= N_ADC || soc == 0U || soc >= N_XSOC) {
        return 0xFFFFU;
    }
    a = &F.adc[module];
    if (!a->powered || !a->xsoc_configured[soc]) {
        return 0xFFFFU;
    }
    switch (a->xsoc_trigger[soc]) {
    case ADC_TRIGGER_EPWM1_SOCA: return soc_tick(&F.epwm, 0);
    case ADC_TRIGGER_EPWM1_SOCB: return soc_tick(&F.epwm, 1);
    case ADC_TRIGGER_EPWM2_SOCA: return soc_tick(&F.aux[0], 0);
    case ADC_TRIGGER_EPWM2_SOCB: return soc_tick(&F.aux[0], 1);
    case ADC_TRIGGER_EPWM3_SOCA: return soc_tick(&F.aux[1], 0);
    case ADC_TRIGGER_EPWM4_SOCA: return soc_tick(&F.aux[2], 0);
    case ADC_TRIGGER_EPWM4_SOCB: return soc_tick(&F.aux[2], 1);
    case ADC_TRIGGER_EPWM5_SOCA: return soc_tick(&F.aux[3], 0);
    default: return 0xFFFFU;
    }
}

uint16_t fake_soc_channel(uint16_t module, uint16_t soc)
{
    return (module < N_ADC && soc > 0U && soc < N_XSOC) ? F.adc[module].xsoc_channel[soc] : 0xFFFFU;
}

void fake_set_soc_result(uint16_t module, uint16_t soc, uint16_t code)
{
    if (module < N_ADC && soc > 0U && soc < N_XSOC) {
        F.adc[module].xresult[soc] = code;
    }
}

/* ---- the test bench's side ---------------------------------------------------------------- */
void fake_reset(double vdda)
{
    memset(&F, 0, sizeof F);
    F.vdda = vdda;
    F.epwm.cmpa_shadow_on_zero = 0;      /* reset: immediate load (TRM), until the firmware sets shadowing */
    F.timer = 0xFFFFFFFFU;
}

void fake_set_input_code(uint16_t module, uint16_t adcin, uint16_t code)
{
    if (module < N_ADC && adcin < 16U) {
        F.input_code[module][adcin] = code;
    }
}

void fake_set_pin_peak(uint16_t module, uint16_t adcin, double volts)
{
    if (module < N_ADC && adcin < 16U) {
        F.pin_peak[module][adcin] = volts;
    }
}

/* CMPSSn's positive input pin (module, adcin): the F2837xD's fixed analog connections */
static const int16_t cmpss_pin[N_CMPSS][2] = { {0, 2}, {0, 4}, {1, 2}, {0, 14}, {2, 4}, {2, 2}, {3, 0}, {3, 2} };

static void comparators(void)
{
    int n;
    uint16_t tripin4 = 0;
    for (n = 0; n < N_CMPSS; ++n) {
        const Cmpss *c = &F.cmpss[n];
        const double v = F.pin_peak[cmpss_pin[n][0]][cmpss_pin[n][1]];
        const double threshold = (double)c->dac_high / 4096.0 * F.vdda;
        const uint32_t mux = 1U << (2 * n);          /* CMPSSn CTRIPH rides ePWM X-BAR mux 2(n-1) */
        if (c->enabled && c->configured && v > threshold && (F.trip4_mux_enabled & mux) && (F.trip4_mux_config & mux)) {
            tripin4 = 1;
        }
    }
    for (n = -1; n < 4; ++n) {                      /* every module set to trip on DCAEVT1 */
        Epwm *e = n < 0 ? &F.epwm : &F.aux[n];
        if (tripin4 && e->dcah_input == (uint16_t)EPWM_DC_TRIP_TRIPIN4
                && e->dca1_condition == (uint16_t)EPWM_TZ_EVENT_DCXH_HIGH && (e->tzsel & EPWM_TZ_SIGNAL_DCAEVT1)) {
            e->tz_flags |= EPWM_TZ_FLAG_OST;
        }
    }
}

int16_t fake_period_start(void)
{
    int m;
    int16_t fire = 0;
    comparators();                                   /* the last period's peaks, seen in hardware */
    if (!F.epwm.running || F.epwm.counter_mode != (uint16_t)EPWM_COUNTER_MODE_UP) {
        return 0;
    }
    shadow_loads(&F.epwm);
    for (m = 0; m < 4; ++m) {
        shadow_loads(&F.aux[m]);
        if (F.epwm.sync_out_zero && F.aux[m].phase_load) {      /* ePWM1's SYNCO at zero reaches it */
            if (F.aux[m].cmpa_shadow_on_sync) { F.aux[m].cmpa = F.aux[m].cmpa_shadow; }
            if (F.aux[m].aq_shadow_on_sync) { F.aux[m].aq = F.aux[m].aq_shadow; }
        }
    }
    if (!(F.epwm.soca_enabled && F.epwm.soca_source == (uint16_t)EPWM_SOC_TBCTR_ZERO && F.epwm.soca_prescale == 1U)) {
        return 0;
    }
    for (m = 0; m < N_ADC; ++m) {
        Adc *a = &F.adc[m];
        if (a->powered && a->soc_configured && a->soc_trigger == (uint16_t)ADC_TRIGGER_EPWM1_SOCA) {
            a->result = F.input_code[m][a->soc_channel];
            if (a->int_enabled && a->int_source == 0U) {
                a->int_flag = 1;
            }
        }
    }
    for (m = 0; m < N_ADC; ++m) {
        const uint32_t ints[N_ADC] = { INT_ADCA1, INT_ADCB1, INT_ADCC1, INT_ADCD1 };
        if (F.adc[m].int_flag && F.handler_int == ints[m]) {
            fire = 1;
        }
    }
    return fire;
}

int16_t fake_dispatch(void)
{
    if (!F.eint || F.handler == NULL || F.int_enabled != F.handler_int || F.pie_ack_pending) {
        return 0;                         /* masked, unregistered, or the group not acknowledged */
    }
    F.pie_ack_pending = 1;
    F.handler();
    return 1;
}

void fake_gate(uint16_t *cmpa, uint16_t *aq, int16_t *tripped)
{
    const Epwm *g = gate();
    *cmpa = g ? g->cmpa : 0U;
    *aq = g ? g->aq : 0U;
    *tripped = (int16_t)(g == NULL || ((g->tz_flags & EPWM_TZ_FLAG_OST) != 0U
                                       && g->tz_action_a == (uint16_t)EPWM_TZ_ACTION_LOW) || !F.epwm.running);
}

void fake_shadow(uint16_t *cmpa, uint16_t *aq)
{
    const Epwm *g = gate();
    *cmpa = g ? g->cmpa_shadow : 0U;
    *aq = g ? g->aq_shadow : 0U;
}

void fake_set_shadow(uint16_t cmpa, uint16_t aq)
{
    Epwm *g = gate();
    if (g) {
        g->cmpa_shadow = cmpa;
        g->aq_shadow = aq;
    }
}

uint16_t fake_tz_flags(void)
{
    const Epwm *g = gate();
    return g ? g->tz_flags : 0U;
}

const char *fake_log(void)
{
    return F.log;
}

/* ---- driverlib ------------------------------------------------------------------------------ */
void Device_init(void) { log_call("Device_init", 0); }
void Device_initGPIO(void) { log_call("Device_initGPIO", 0); }
void fake_delay_us(uint32_t us) { (void)us; }
void fake_eint(void) { F.eint = 1; log_call("EINT", 0); }

void EPWM_setClockPrescaler(uint32_t base, EPWM_ClockDivider prescaler, EPWM_HSClockDivider highSpeedPrescaler)
{
    log_call("EPWM_setClockPrescaler", 3, base, (uint32_t)prescaler, (uint32_t)highSpeedPrescaler);
}
void EPWM_setTimeBaseCounterMode(uint32_t base, EPWM_TimeBaseCountMode counterMode)
{
    log_call("EPWM_setTimeBaseCounterMode", 2, base, (uint32_t)counterMode);
    if (epwm(base)) { epwm(base)->counter_mode = (uint16_t)counterMode; }
}
void EPWM_setTimeBasePeriod(uint32_t base, uint16_t periodCount)
{
    log_call("EPWM_setTimeBasePeriod", 2, base, (uint32_t)periodCount);
    if (epwm(base)) { epwm(base)->tbprd = periodCount; }
}
void EPWM_setTimeBaseCounter(uint32_t base, uint16_t count) { log_call("EPWM_setTimeBaseCounter", 2, base, (uint32_t)count); }
void EPWM_disablePhaseShiftLoad(uint32_t base)
{
    log_call("EPWM_disablePhaseShiftLoad", 1, base);
    if (epwm(base)) { epwm(base)->phase_load = 0; }
}
void EPWM_enablePhaseShiftLoad(uint32_t base)
{
    log_call("EPWM_enablePhaseShiftLoad", 1, base);
    if (epwm(base)) { epwm(base)->phase_load = 1; }
}
void EPWM_setPhaseShift(uint32_t base, uint16_t phaseCount)
{
    log_call("EPWM_setPhaseShift", 2, base, (uint32_t)phaseCount);
    if (epwm(base)) { epwm(base)->phase = phaseCount; }
}
void EPWM_setSyncOutPulseMode(uint32_t base, EPWM_SyncOutPulseMode mode)
{
    log_call("EPWM_setSyncOutPulseMode", 2, base, (uint32_t)mode);
    if (epwm(base)) { epwm(base)->sync_out_zero = (uint16_t)(mode == EPWM_SYNC_OUT_PULSE_ON_COUNTER_ZERO); }
}
void EPWM_setCounterCompareShadowLoadMode(uint32_t base, EPWM_CounterCompareModule compModule,
                                          EPWM_CounterCompareLoadMode loadMode)
{
    log_call("EPWM_setCounterCompareShadowLoadMode", 3, base, (uint32_t)compModule, (uint32_t)loadMode);
    if (epwm(base)) {
        const uint16_t on_zero = (uint16_t)(loadMode == EPWM_COMP_LOAD_ON_CNTR_ZERO);
        if (compModule == EPWM_COUNTER_COMPARE_A) {
            epwm(base)->cmpa_shadow_on_zero = on_zero;
            epwm(base)->cmpa_shadow_on_sync = (uint16_t)(loadMode == EPWM_COMP_LOAD_ON_SYNC_ONLY);
        }
        if (compModule == EPWM_COUNTER_COMPARE_C) { epwm(base)->cmpc_shadow_on_zero = on_zero; }
        if (compModule == EPWM_COUNTER_COMPARE_D) { epwm(base)->cmpd_shadow_on_zero = on_zero; }
    }
}
void EPWM_setActionQualifierShadowLoadMode(uint32_t base, EPWM_ActionQualifierModule aqModule,
                                           EPWM_ActionQualifierLoadMode loadMode)
{
    log_call("EPWM_setActionQualifierShadowLoadMode", 3, base, (uint32_t)aqModule, (uint32_t)loadMode);
    if (epwm(base) && aqModule == EPWM_ACTION_QUALIFIER_A) {
        epwm(base)->aq_shadow_on_zero = (uint16_t)(loadMode == EPWM_AQ_LOAD_ON_CNTR_ZERO);
        epwm(base)->aq_shadow_on_sync = (uint16_t)(loadMode == EPWM_AQ_LOAD_ON_SYNC_ONLY);
    }
}
void EPWM_setCounterCompareValue(uint32_t base, EPWM_CounterCompareModule compModule, uint16_t compCount)
{
    Epwm *e = epwm(base);
    if (e && compModule == EPWM_COUNTER_COMPARE_A) {
        e->cmpa_shadow = compCount;
        if (!e->cmpa_shadow_on_zero && !e->cmpa_shadow_on_sync) { e->cmpa = compCount; }
    }
    if (e && compModule == EPWM_COUNTER_COMPARE_C) {
        e->cmpc_shadow = compCount;
        if (!e->cmpc_shadow_on_zero) { e->cmpc = compCount; }
    }
    if (e && compModule == EPWM_COUNTER_COMPARE_D) {
        e->cmpd_shadow = compCount;
        if (!e->cmpd_shadow_on_zero) { e->cmpd = compCount; }
    }
}
void EPWM_setActionQualifierActionComplete(uint32_t base, EPWM_ActionQualifierOutputModule epwmOutput,
                                           uint16_t action)
{
    Epwm *e = epwm(base);
    if (e && epwmOutput == EPWM_AQ_OUTPUT_A) {
        e->aq_shadow = action;
        if (!e->aq_shadow_on_zero && !e->aq_shadow_on_sync) { e->aq = action; }
    }
}
void EPWM_setADCTriggerSource(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType,
                              EPWM_ADCStartOfConversionSource socSource)
{
    log_call("EPWM_setADCTriggerSource", 3, base, (uint32_t)adcSOCType, (uint32_t)socSource);
    if (epwm(base) && adcSOCType == EPWM_SOC_A) { epwm(base)->soca_source = (uint16_t)socSource; }
    if (epwm(base) && adcSOCType == EPWM_SOC_B) { epwm(base)->socb_source = (uint16_t)socSource; }
}
void EPWM_setADCTriggerEventPrescale(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType, uint16_t preScaleCount)
{
    log_call("EPWM_setADCTriggerEventPrescale", 3, base, (uint32_t)adcSOCType, (uint32_t)preScaleCount);
    if (epwm(base) && adcSOCType == EPWM_SOC_A) { epwm(base)->soca_prescale = preScaleCount; }
    if (epwm(base) && adcSOCType == EPWM_SOC_B) { epwm(base)->socb_prescale = preScaleCount; }
}
void EPWM_enableADCTrigger(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType)
{
    log_call("EPWM_enableADCTrigger", 2, base, (uint32_t)adcSOCType);
    if (epwm(base) && adcSOCType == EPWM_SOC_A) { epwm(base)->soca_enabled = 1; }
    if (epwm(base) && adcSOCType == EPWM_SOC_B) { epwm(base)->socb_enabled = 1; }
}
void EPWM_setTripZoneAction(uint32_t base, EPWM_TripZoneEvent tzEvent, EPWM_TripZoneAction tzAction)
{
    log_call("EPWM_setTripZoneAction", 3, base, (uint32_t)tzEvent, (uint32_t)tzAction);
    if (epwm(base) && tzEvent == EPWM_TZ_ACTION_EVENT_TZA) { epwm(base)->tz_action_a = (uint16_t)tzAction; }
}
void EPWM_forceTripZoneEvent(uint32_t base, uint16_t tzForceEvent)
{
    log_call("EPWM_forceTripZoneEvent", 2, base, (uint32_t)tzForceEvent);
    if (epwm(base) && (tzForceEvent & EPWM_TZ_FORCE_EVENT_OST)) { epwm(base)->tz_flags |= EPWM_TZ_FLAG_OST; }
}
void EPWM_clearTripZoneFlag(uint32_t base, uint16_t tzFlags)
{
    log_call("EPWM_clearTripZoneFlag", 2, base, (uint32_t)tzFlags);
    if (epwm(base)) { epwm(base)->tz_flags = (uint16_t)(epwm(base)->tz_flags & ~tzFlags); }
}
uint16_t EPWM_getTripZoneFlagStatus(uint32_t base)
{
    return epwm(base) ? epwm(base)->tz_flags : 0U;
}
void EPWM_enableTripZoneSignals(uint32_t base, uint16_t tzSignal)
{
    log_call("EPWM_enableTripZoneSignals", 2, base, (uint32_t)tzSignal);
    if (epwm(base)) { epwm(base)->tzsel |= tzSignal; }
}
void EPWM_selectDigitalCompareTripInput(uint32_t base, EPWM_DigitalCompareTripInput tripSource,
                                        EPWM_DigitalCompareType dcType)
{
    log_call("EPWM_selectDigitalCompareTripInput", 3, base, (uint32_t)tripSource, (uint32_t)dcType);
    if (epwm(base) && dcType == EPWM_DC_TYPE_DCAH) { epwm(base)->dcah_input = (uint16_t)tripSource; }
}
void EPWM_setTripZoneDigitalCompareEventCondition(uint32_t base, EPWM_TripZoneDigitalCompareOutput dcType,
                                                  EPWM_TripZoneDigitalCompareOutputEvent dcEvent)
{
    log_call("EPWM_setTripZoneDigitalCompareEventCondition", 3, base, (uint32_t)dcType, (uint32_t)dcEvent);
    if (epwm(base) && dcType == EPWM_TZ_DC_OUTPUT_A1) { epwm(base)->dca1_condition = (uint16_t)dcEvent; }
}
void EPWM_setDigitalCompareEventSource(uint32_t base, EPWM_DigitalCompareModule dcModule,
                                       EPWM_DigitalCompareEvent dcEvent, EPWM_DigitalCompareEventSource dcEventSource)
{
    log_call("EPWM_setDigitalCompareEventSource", 4, base, (uint32_t)dcModule, (uint32_t)dcEvent,
             (uint32_t)dcEventSource);
}

void ADC_setPrescaler(uint32_t base, ADC_ClkPrescale clkPrescale)
{
    log_call("ADC_setPrescaler", 2, base, (uint32_t)clkPrescale);
}
void ADC_setMode(uint32_t base, ADC_Resolution resolution, ADC_SignalMode signalMode)
{
    log_call("ADC_setMode", 3, base, (uint32_t)resolution, (uint32_t)signalMode);
}
void ADC_setInterruptPulseMode(uint32_t base, ADC_PulseMode pulseMode)
{
    log_call("ADC_setInterruptPulseMode", 2, base, (uint32_t)pulseMode);
}
void ADC_enableConverter(uint32_t base)
{
    log_call("ADC_enableConverter", 1, base);
    if (adc_index(base) >= 0) { F.adc[adc_index(base)].powered = 1; }
}
void ADC_setupSOC(uint32_t base, ADC_SOCNumber socNumber, ADC_Trigger trigger, ADC_Channel channel,
                  uint32_t sampleWindow)
{
    log_call("ADC_setupSOC", 5, base, (uint32_t)socNumber, (uint32_t)trigger, (uint32_t)channel, sampleWindow);
    if (adc_index(base) >= 0 && socNumber == ADC_SOC_NUMBER0) {
        Adc *a = &F.adc[adc_index(base)];
        a->soc_trigger = (uint16_t)trigger;
        a->soc_channel = (uint16_t)((uint16_t)channel & 15U);
        a->soc_acqps = (uint16_t)sampleWindow;
        a->soc_configured = 1;
    } else if (adc_index(base) >= 0 && (uint32_t)socNumber < N_XSOC) {
        Adc *a = &F.adc[adc_index(base)];
        a->xsoc_trigger[socNumber] = (uint16_t)trigger;
        a->xsoc_channel[socNumber] = (uint16_t)((uint16_t)channel & 15U);
        a->xsoc_acqps[socNumber] = (uint16_t)sampleWindow;
        a->xsoc_configured[socNumber] = 1;
    }
}
void ADC_setInterruptSource(uint32_t base, ADC_IntNumber adcIntNum, uint16_t intTrigger)
{
    log_call("ADC_setInterruptSource", 3, base, (uint32_t)adcIntNum, (uint32_t)intTrigger);
    if (adc_index(base) >= 0 && adcIntNum == ADC_INT_NUMBER1) { F.adc[adc_index(base)].int_source = intTrigger; }
}
void ADC_enableInterrupt(uint32_t base, ADC_IntNumber adcIntNum)
{
    log_call("ADC_enableInterrupt", 2, base, (uint32_t)adcIntNum);
    if (adc_index(base) >= 0 && adcIntNum == ADC_INT_NUMBER1) { F.adc[adc_index(base)].int_enabled = 1; }
}
void ADC_clearInterruptStatus(uint32_t base, ADC_IntNumber adcIntNum)
{
    if (adc_index(base) >= 0 && adcIntNum == ADC_INT_NUMBER1) { F.adc[adc_index(base)].int_flag = 0; }
}
uint16_t ADC_readResult(uint32_t resultBase, ADC_SOCNumber socNumber)
{
    const int m = adc_index(resultBase);
    if (m >= 0 && socNumber == ADC_SOC_NUMBER0) {
        return F.adc[m].result;
    }
    return (m >= 0 && (uint32_t)socNumber < N_XSOC) ? F.adc[m].xresult[socNumber] : 0U;
}

void CMPSS_enableModule(uint32_t base)
{
    log_call("CMPSS_enableModule", 1, base);
    if (cmpss_index(base) >= 0) { F.cmpss[cmpss_index(base)].enabled = 1; }
}
void CMPSS_configDAC(uint32_t base, uint16_t config) { log_call("CMPSS_configDAC", 2, base, (uint32_t)config); }
void CMPSS_configHighComparator(uint32_t base, uint16_t config)
{
    log_call("CMPSS_configHighComparator", 2, base, (uint32_t)config);
    if (cmpss_index(base) >= 0) { F.cmpss[cmpss_index(base)].configured = (uint16_t)(config == CMPSS_INSRC_DAC); }
}
void CMPSS_setDACValueHigh(uint32_t base, uint16_t value)
{
    log_call("CMPSS_setDACValueHigh", 2, base, (uint32_t)value);
    if (cmpss_index(base) >= 0) { F.cmpss[cmpss_index(base)].dac_high = value; }
}
void CMPSS_configOutputsHigh(uint32_t base, uint16_t config) { log_call("CMPSS_configOutputsHigh", 2, base, (uint32_t)config); }

void XBAR_setEPWMMuxConfig(XBAR_TripNum trip, XBAR_EPWMMuxConfig muxConfig)
{
    const uint32_t mux = (uint32_t)muxConfig >> 9;
    log_call("XBAR_setEPWMMuxConfig", 2, (uint32_t)trip, (uint32_t)muxConfig);
    if (trip == XBAR_TRIP4 && ((uint32_t)muxConfig & 0x1FFU) == 0U && mux % 2U == 0U) {
        F.trip4_mux_config |= 1U << mux;           /* select 0 on an even mux: CMPSS(mux/2 + 1) CTRIPH */
    }
}
void XBAR_enableEPWMMux(XBAR_TripNum trip, uint32_t muxes)
{
    log_call("XBAR_enableEPWMMux", 2, (uint32_t)trip, muxes);
    if (trip == XBAR_TRIP4) { F.trip4_mux_enabled |= muxes; }
}

void SysCtl_setEPWMClockDivider(SysCtl_EPWMCLKDivider divider) { log_call("SysCtl_setEPWMClockDivider", 1, (uint32_t)divider); }
void SysCtl_disablePeripheral(SysCtl_PeripheralPCLOCKCR peripheral)
{
    log_call("SysCtl_disablePeripheral", 1, (uint32_t)peripheral);
    if (peripheral == SYSCTL_PERIPH_CLK_TBCLKSYNC) { F.epwm.running = 0; }
}
void SysCtl_enablePeripheral(SysCtl_PeripheralPCLOCKCR peripheral)
{
    log_call("SysCtl_enablePeripheral", 1, (uint32_t)peripheral);
    if (peripheral == SYSCTL_PERIPH_CLK_TBCLKSYNC) { F.epwm.running = 1; }
}
void GPIO_setPinConfig(uint32_t pinConfig)
{
    log_call("GPIO_setPinConfig", 1, pinConfig);
    if (pinConfig == GPIO_0_EPWM1A || pinConfig == GPIO_2_EPWM2A) { F.gate_pin = pinConfig; }
}
void GPIO_setPadConfig(uint32_t pin, uint32_t pinType) { log_call("GPIO_setPadConfig", 2, pin, pinType); }
void GPIO_setDirectionMode(uint32_t pin, GPIO_Direction pinIO) { log_call("GPIO_setDirectionMode", 2, pin, (uint32_t)pinIO); }
void GPIO_writePin(uint32_t pin, uint32_t outVal) { log_call("GPIO_writePin", 2, pin, outVal); }
void MemCfg_setGSRAMMasterSel(uint32_t ramSections, MemCfg_GSRAMMasterSel masterSel)
{
    log_call("MemCfg_setGSRAMMasterSel", 2, ramSections, (uint32_t)masterSel);
}

void Interrupt_initModule(void) { log_call("Interrupt_initModule", 0); }
void Interrupt_initVectorTable(void) { log_call("Interrupt_initVectorTable", 0); }
void Interrupt_register(uint32_t interruptNumber, void (*handler)(void))
{
    log_call("Interrupt_register", 1, interruptNumber);
    F.handler = handler;
    F.handler_int = interruptNumber;
}
void Interrupt_enable(uint32_t interruptNumber)
{
    log_call("Interrupt_enable", 1, interruptNumber);
    F.int_enabled = interruptNumber;
}
void Interrupt_clearACKGroup(uint16_t group)
{
    if (group & INTERRUPT_ACK_GROUP1) { F.pie_ack_pending = 0; }
}

void CPUTimer_setPeriod(uint32_t base, uint32_t periodCount) { log_call("CPUTimer_setPeriod", 2, base, periodCount); }
void CPUTimer_setPreScaler(uint32_t base, uint16_t prescaler) { log_call("CPUTimer_setPreScaler", 2, base, (uint32_t)prescaler); }
void CPUTimer_startTimer(uint32_t base) { log_call("CPUTimer_startTimer", 1, base); }
uint32_t CPUTimer_getTimerCount(uint32_t base)
{
    (void)base;
    return F.timer--;                      /* no cycle model on the host: one count per read */
}

/* IPC: index 0 carries CPU1 -> CPU2 (CPU1's L-to-R, CPU2's R-to-L), index 1 the reverse */
static uint32_t *ipc_to_remote(IPC_Type_t t) { return &F.ipc[t == IPC_CPU1_L_CPU2_R ? 0 : 1]; }
static uint32_t *ipc_from_remote(IPC_Type_t t) { return &F.ipc[t == IPC_CPU1_L_CPU2_R ? 1 : 0]; }
void IPC_setFlagLtoR(IPC_Type_t ipcType, uint32_t flags) { *ipc_to_remote(ipcType) |= flags; }
void IPC_ackFlagRtoL(IPC_Type_t ipcType, uint32_t flags) { *ipc_from_remote(ipcType) &= ~flags; }
bool IPC_isFlagBusyLtoR(IPC_Type_t ipcType, uint32_t flags) { return (*ipc_to_remote(ipcType) & flags) != 0U; }
bool IPC_isFlagBusyRtoL(IPC_Type_t ipcType, uint32_t flags) { return (*ipc_from_remote(ipcType) & flags) != 0U; }
