/* driverlib.h (host fake): the subset of C2000Ware's f2837xd driverlib that pecgen's generated
 * firmware calls, with the same names, prototypes and enum values, implemented by
 * fake_driverlib.c. The fake records every configuration call (fake_control.h) and models
 * the registers the control loop depends on: the ePWM's CMPA/AQCTLA shadow load at zero, its
 * one-shot trip, the ADC SOC results and interrupt flag, the PIE acknowledge, the CMPSS
 * comparators through the ePWM X-BAR, the IPC flags and CPU timer 1.
 *
 * It is a test double, not a simulator of the device: what it does not model (clock trees,
 * EALLOW protection, the S+H timing) the tests do not rely on. Values: C2000Ware 5.x.
 */
#ifndef PEC_FAKE_DRIVERLIB_H
#define PEC_FAKE_DRIVERLIB_H

#include <stdbool.h>
#include <stdint.h>

/* --- hw_memmap.h / hw_ints.h ------------------------------------------------------------ */
#define EPWM1_BASE          0x00004000U
#define EPWM2_BASE          0x00004100U
#define EPWM3_BASE          0x00004200U
#define EPWM4_BASE          0x00004300U
#define EPWM5_BASE          0x00004400U
#define ADCA_BASE           0x00007400U
#define ADCB_BASE           0x00007480U
#define ADCC_BASE           0x00007500U
#define ADCD_BASE           0x00007580U
#define ADCARESULT_BASE     0x00000B00U
#define ADCBRESULT_BASE     0x00000B20U
#define ADCCRESULT_BASE     0x00000B40U
#define ADCDRESULT_BASE     0x00000B60U
#define CMPSS1_BASE         0x00005C80U
#define CMPSS2_BASE         0x00005CA0U
#define CMPSS3_BASE         0x00005CC0U
#define CMPSS4_BASE         0x00005CE0U
#define CMPSS5_BASE         0x00005D00U
#define CMPSS6_BASE         0x00005D20U
#define CMPSS7_BASE         0x00005D40U
#define CMPSS8_BASE         0x00005D60U
#define CPUTIMER1_BASE      0x00000C08U
#define INT_ADCA1           0x00200040U
#define INT_ADCB1           0x00200041U
#define INT_ADCC1           0x00200042U
#define INT_ADCD1           0x00200045U
#define INTERRUPT_ACK_GROUP1 0x0001U

/* --- epwm.h ----------------------------------------------------------------------------- */
typedef enum { EPWM_COUNTER_MODE_UP = 0, EPWM_COUNTER_MODE_DOWN = 1, EPWM_COUNTER_MODE_UP_DOWN = 2,
               EPWM_COUNTER_MODE_STOP_FREEZE = 3 } EPWM_TimeBaseCountMode;
typedef enum { EPWM_CLOCK_DIVIDER_1 = 0, EPWM_CLOCK_DIVIDER_2 = 1, EPWM_CLOCK_DIVIDER_4 = 2 } EPWM_ClockDivider;
typedef enum { EPWM_HSCLOCK_DIVIDER_1 = 0, EPWM_HSCLOCK_DIVIDER_2 = 1, EPWM_HSCLOCK_DIVIDER_4 = 2 } EPWM_HSClockDivider;
typedef enum { EPWM_COUNTER_COMPARE_A = 0, EPWM_COUNTER_COMPARE_B = 2, EPWM_COUNTER_COMPARE_C = 5,
               EPWM_COUNTER_COMPARE_D = 7 } EPWM_CounterCompareModule;
typedef enum { EPWM_COMP_LOAD_ON_CNTR_ZERO = 0, EPWM_COMP_LOAD_ON_CNTR_PERIOD = 1,
               EPWM_COMP_LOAD_ON_CNTR_ZERO_PERIOD = 2, EPWM_COMP_LOAD_FREEZE = 3,
               EPWM_COMP_LOAD_ON_SYNC_ONLY = 8 } EPWM_CounterCompareLoadMode;
typedef enum { EPWM_ACTION_QUALIFIER_A = 0, EPWM_ACTION_QUALIFIER_B = 2 } EPWM_ActionQualifierModule;
typedef enum { EPWM_AQ_LOAD_ON_CNTR_ZERO = 0, EPWM_AQ_LOAD_ON_CNTR_PERIOD = 1,
               EPWM_AQ_LOAD_ON_CNTR_ZERO_PERIOD = 2, EPWM_AQ_LOAD_FREEZE = 3,
               EPWM_AQ_LOAD_ON_SYNC_ONLY = 8 } EPWM_ActionQualifierLoadMode;
typedef enum { EPWM_SYNC_OUT_PULSE_ON_SOFTWARE = 0, EPWM_SYNC_OUT_PULSE_ON_COUNTER_ZERO = 1,
               EPWM_SYNC_OUT_PULSE_DISABLED = 4 } EPWM_SyncOutPulseMode;
typedef enum { EPWM_AQ_OUTPUT_A = 0, EPWM_AQ_OUTPUT_B = 2 } EPWM_ActionQualifierOutputModule;
typedef enum {
    EPWM_AQ_OUTPUT_NO_CHANGE_ZERO = 0x0, EPWM_AQ_OUTPUT_LOW_ZERO = 0x1, EPWM_AQ_OUTPUT_HIGH_ZERO = 0x2,
    EPWM_AQ_OUTPUT_TOGGLE_ZERO = 0x3, EPWM_AQ_OUTPUT_LOW_PERIOD = 0x4, EPWM_AQ_OUTPUT_HIGH_PERIOD = 0x8,
    EPWM_AQ_OUTPUT_LOW_UP_CMPA = 0x10, EPWM_AQ_OUTPUT_HIGH_UP_CMPA = 0x20, EPWM_AQ_OUTPUT_TOGGLE_UP_CMPA = 0x30
} EPWM_ActionQualifierEventAction;
typedef enum { EPWM_SOC_A = 0, EPWM_SOC_B = 1 } EPWM_ADCStartOfConversionType;
typedef enum { EPWM_SOC_DCxEVT1 = 0, EPWM_SOC_TBCTR_ZERO = 1, EPWM_SOC_TBCTR_PERIOD = 2,
               EPWM_SOC_TBCTR_ZERO_OR_PERIOD = 3, EPWM_SOC_TBCTR_U_CMPA = 4, EPWM_SOC_TBCTR_U_CMPC = 8,
               EPWM_SOC_TBCTR_U_CMPD = 10 } EPWM_ADCStartOfConversionSource;
typedef enum { EPWM_TZ_ACTION_EVENT_TZA = 0, EPWM_TZ_ACTION_EVENT_TZB = 2 } EPWM_TripZoneEvent;
typedef enum { EPWM_TZ_ACTION_HIGH_Z = 0, EPWM_TZ_ACTION_HIGH = 1, EPWM_TZ_ACTION_LOW = 2,
               EPWM_TZ_ACTION_DISABLE = 3 } EPWM_TripZoneAction;
typedef enum { EPWM_DC_TRIP_TRIPIN1 = 0, EPWM_DC_TRIP_TRIPIN2 = 1, EPWM_DC_TRIP_TRIPIN3 = 2,
               EPWM_DC_TRIP_TRIPIN4 = 3, EPWM_DC_TRIP_TRIPIN5 = 4 } EPWM_DigitalCompareTripInput;
typedef enum { EPWM_DC_TYPE_DCAH = 0, EPWM_DC_TYPE_DCAL = 1, EPWM_DC_TYPE_DCBH = 2,
               EPWM_DC_TYPE_DCBL = 3 } EPWM_DigitalCompareType;
typedef enum { EPWM_TZ_DC_OUTPUT_A1 = 0, EPWM_TZ_DC_OUTPUT_A2 = 3, EPWM_TZ_DC_OUTPUT_B1 = 6,
               EPWM_TZ_DC_OUTPUT_B2 = 9 } EPWM_TripZoneDigitalCompareOutput;
typedef enum { EPWM_TZ_EVENT_DC_DISABLED = 0, EPWM_TZ_EVENT_DCXH_LOW = 1, EPWM_TZ_EVENT_DCXH_HIGH = 2,
               EPWM_TZ_EVENT_DCXL_LOW = 3, EPWM_TZ_EVENT_DCXL_HIGH = 4 } EPWM_TripZoneDigitalCompareOutputEvent;
typedef enum { EPWM_DC_MODULE_A = 0, EPWM_DC_MODULE_B = 1 } EPWM_DigitalCompareModule;
typedef enum { EPWM_DC_EVENT_1 = 0, EPWM_DC_EVENT_2 = 1 } EPWM_DigitalCompareEvent;
typedef enum { EPWM_DC_EVENT_SOURCE_ORIG_SIGNAL = 0, EPWM_DC_EVENT_SOURCE_FILT_SIGNAL = 1 } EPWM_DigitalCompareEventSource;
#define EPWM_TZ_SIGNAL_OSHT1     0x0100U
#define EPWM_TZ_SIGNAL_DCAEVT1   0x4000U
#define EPWM_TZ_INTERRUPT        0x0001U
#define EPWM_TZ_FLAG_OST         0x0004U
#define EPWM_TZ_FORCE_EVENT_OST  0x0004U

void EPWM_setClockPrescaler(uint32_t base, EPWM_ClockDivider prescaler, EPWM_HSClockDivider highSpeedPrescaler);
void EPWM_setTimeBaseCounterMode(uint32_t base, EPWM_TimeBaseCountMode counterMode);
void EPWM_setTimeBasePeriod(uint32_t base, uint16_t periodCount);
void EPWM_setTimeBaseCounter(uint32_t base, uint16_t count);
void EPWM_disablePhaseShiftLoad(uint32_t base);
void EPWM_enablePhaseShiftLoad(uint32_t base);
void EPWM_setPhaseShift(uint32_t base, uint16_t phaseCount);
void EPWM_setSyncOutPulseMode(uint32_t base, EPWM_SyncOutPulseMode mode);
void EPWM_setCounterCompareShadowLoadMode(uint32_t base, EPWM_CounterCompareModule compModule,
                                          EPWM_CounterCompareLoadMode loadMode);
void EPWM_setActionQualifierShadowLoadMode(uint32_t base, EPWM_ActionQualifierModule aqModule,
                                           EPWM_ActionQualifierLoadMode loadMode);
void EPWM_setCounterCompareValue(uint32_t base, EPWM_CounterCompareModule compModule, uint16_t compCount);
void EPWM_setActionQualifierActionComplete(uint32_t base, EPWM_ActionQualifierOutputModule epwmOutput,
                                           uint16_t action);
void EPWM_setADCTriggerSource(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType,
                              EPWM_ADCStartOfConversionSource socSource);
void EPWM_setADCTriggerEventPrescale(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType, uint16_t preScaleCount);
void EPWM_enableADCTrigger(uint32_t base, EPWM_ADCStartOfConversionType adcSOCType);
void EPWM_setTripZoneAction(uint32_t base, EPWM_TripZoneEvent tzEvent, EPWM_TripZoneAction tzAction);
void EPWM_forceTripZoneEvent(uint32_t base, uint16_t tzForceEvent);
void EPWM_clearTripZoneFlag(uint32_t base, uint16_t tzFlags);
uint16_t EPWM_getTripZoneFlagStatus(uint32_t base);
void EPWM_enableTripZoneSignals(uint32_t base, uint16_t tzSignal);
void EPWM_selectDigitalCompareTripInput(uint32_t base, EPWM_DigitalCompareTripInput tripSource,
                                        EPWM_DigitalCompareType dcType);
void EPWM_setTripZoneDigitalCompareEventCondition(uint32_t base, EPWM_TripZoneDigitalCompareOutput dcType,
                                                  EPWM_TripZoneDigitalCompareOutputEvent dcEvent);
void EPWM_setDigitalCompareEventSource(uint32_t base, EPWM_DigitalCompareModule dcModule,
                                       EPWM_DigitalCompareEvent dcEvent, EPWM_DigitalCompareEventSource dcEventSource);

/* --- adc.h ------------------------------------------------------------------------------- */
typedef enum { ADC_CLK_DIV_1_0 = 0U, ADC_CLK_DIV_2_0 = 2U, ADC_CLK_DIV_4_0 = 6U } ADC_ClkPrescale;
typedef enum { ADC_RESOLUTION_12BIT = 0x00U, ADC_RESOLUTION_16BIT = 0x40U } ADC_Resolution;
typedef enum { ADC_MODE_SINGLE_ENDED = 0x00U, ADC_MODE_DIFFERENTIAL = 0x80U } ADC_SignalMode;
typedef enum { ADC_PULSE_END_OF_ACQ_WIN = 0x00U, ADC_PULSE_END_OF_CONV = 0x04U } ADC_PulseMode;
typedef enum { ADC_SOC_NUMBER0 = 0U, ADC_SOC_NUMBER1 = 1U, ADC_SOC_NUMBER2 = 2U, ADC_SOC_NUMBER3 = 3U,
               ADC_SOC_NUMBER4 = 4U, ADC_SOC_NUMBER5 = 5U, ADC_SOC_NUMBER6 = 6U } ADC_SOCNumber;
typedef enum { ADC_TRIGGER_SW_ONLY = 0U, ADC_TRIGGER_EPWM1_SOCA = 5U, ADC_TRIGGER_EPWM1_SOCB = 6U,
               ADC_TRIGGER_EPWM2_SOCA = 7U, ADC_TRIGGER_EPWM2_SOCB = 8U, ADC_TRIGGER_EPWM3_SOCA = 9U,
               ADC_TRIGGER_EPWM4_SOCA = 11U, ADC_TRIGGER_EPWM4_SOCB = 12U, ADC_TRIGGER_EPWM5_SOCA = 13U } ADC_Trigger;
typedef enum { ADC_CH_ADCIN0 = 0U, ADC_CH_ADCIN1 = 1U, ADC_CH_ADCIN2 = 2U, ADC_CH_ADCIN3 = 3U, ADC_CH_ADCIN4 = 4U,
               ADC_CH_ADCIN5 = 5U, ADC_CH_ADCIN14 = 14U, ADC_CH_ADCIN15 = 15U } ADC_Channel;
typedef enum { ADC_INT_NUMBER1 = 0U, ADC_INT_NUMBER2 = 1U, ADC_INT_NUMBER3 = 2U, ADC_INT_NUMBER4 = 3U } ADC_IntNumber;

void ADC_setPrescaler(uint32_t base, ADC_ClkPrescale clkPrescale);
void ADC_setMode(uint32_t base, ADC_Resolution resolution, ADC_SignalMode signalMode);
void ADC_setInterruptPulseMode(uint32_t base, ADC_PulseMode pulseMode);
void ADC_enableConverter(uint32_t base);
void ADC_setupSOC(uint32_t base, ADC_SOCNumber socNumber, ADC_Trigger trigger, ADC_Channel channel,
                  uint32_t sampleWindow);
void ADC_setInterruptSource(uint32_t base, ADC_IntNumber adcIntNum, uint16_t intTrigger);
void ADC_enableInterrupt(uint32_t base, ADC_IntNumber adcIntNum);
void ADC_clearInterruptStatus(uint32_t base, ADC_IntNumber adcIntNum);
uint16_t ADC_readResult(uint32_t resultBase, ADC_SOCNumber socNumber);

/* --- cmpss.h, xbar.h --------------------------------------------------------------------- */
#define CMPSS_INSRC_DAC        0x0000U
#define CMPSS_DACREF_VDDA      0x0000U
#define CMPSS_DACVAL_SYSCLK    0x0000U
#define CMPSS_DACSRC_SHDW      0x0000U
#define CMPSS_TRIP_ASYNC_COMP  0x0000U
#define CMPSS_TRIP_SYNC_COMP   0x0001U
#define CMPSS_TRIP_FILTER      0x0002U
void CMPSS_enableModule(uint32_t base);
void CMPSS_configDAC(uint32_t base, uint16_t config);
void CMPSS_configHighComparator(uint32_t base, uint16_t config);
void CMPSS_setDACValueHigh(uint32_t base, uint16_t value);
void CMPSS_configOutputsHigh(uint32_t base, uint16_t config);

typedef enum { XBAR_TRIP4 = 0, XBAR_TRIP5 = 2, XBAR_TRIP7 = 4, XBAR_TRIP8 = 6 } XBAR_TripNum;
typedef enum {
    XBAR_EPWM_MUX00_CMPSS1_CTRIPH = 0x0000, XBAR_EPWM_MUX02_CMPSS2_CTRIPH = 0x0400,
    XBAR_EPWM_MUX04_CMPSS3_CTRIPH = 0x0800, XBAR_EPWM_MUX06_CMPSS4_CTRIPH = 0x0C00,
    XBAR_EPWM_MUX08_CMPSS5_CTRIPH = 0x1000, XBAR_EPWM_MUX10_CMPSS6_CTRIPH = 0x1400,
    XBAR_EPWM_MUX12_CMPSS7_CTRIPH = 0x1800, XBAR_EPWM_MUX14_CMPSS8_CTRIPH = 0x1C00
} XBAR_EPWMMuxConfig;
#define XBAR_MUX00 0x00000001U
#define XBAR_MUX02 0x00000004U
#define XBAR_MUX04 0x00000010U
#define XBAR_MUX06 0x00000040U
#define XBAR_MUX08 0x00000100U
#define XBAR_MUX10 0x00000400U
#define XBAR_MUX12 0x00001000U
#define XBAR_MUX14 0x00004000U
void XBAR_setEPWMMuxConfig(XBAR_TripNum trip, XBAR_EPWMMuxConfig muxConfig);
void XBAR_enableEPWMMux(XBAR_TripNum trip, uint32_t muxes);

/* --- sysctl.h, gpio.h, pin_map.h, memcfg.h, interrupt.h, cputimer.h, ipc.h ---------------- */
typedef enum { SYSCTL_EPWMCLK_DIV_1 = 0, SYSCTL_EPWMCLK_DIV_2 = 1 } SysCtl_EPWMCLKDivider;
typedef enum { SYSCTL_PERIPH_CLK_TBCLKSYNC = 0x0200 } SysCtl_PeripheralPCLOCKCR;
void SysCtl_setEPWMClockDivider(SysCtl_EPWMCLKDivider divider);
void SysCtl_disablePeripheral(SysCtl_PeripheralPCLOCKCR peripheral);
void SysCtl_enablePeripheral(SysCtl_PeripheralPCLOCKCR peripheral);

#define GPIO_0_EPWM1A      0x00060001U
#define GPIO_2_EPWM2A      0x00060401U
#define GPIO_PIN_TYPE_STD  0x0000U
typedef enum { GPIO_DIR_MODE_IN = 0, GPIO_DIR_MODE_OUT = 1 } GPIO_Direction;
void GPIO_setPinConfig(uint32_t pinConfig);
void GPIO_setPadConfig(uint32_t pin, uint32_t pinType);
void GPIO_setDirectionMode(uint32_t pin, GPIO_Direction pinIO);
void GPIO_writePin(uint32_t pin, uint32_t outVal);

#define MEMCFG_SECT_GS0    0x04000001U
#define MEMCFG_SECT_GS1    0x04000002U
#define MEMCFG_SECT_GS2    0x04000004U
#define MEMCFG_SECT_GS3    0x04000008U
#define MEMCFG_SECT_GS4    0x04000010U
#define MEMCFG_SECT_GS5    0x04000020U
#define MEMCFG_SECT_GS6    0x04000040U
#define MEMCFG_SECT_GS7    0x04000080U
#define MEMCFG_SECT_GS8    0x04000100U
#define MEMCFG_SECT_GS9    0x04000200U
#define MEMCFG_SECT_GS10   0x04000400U
#define MEMCFG_SECT_GS11   0x04000800U
#define MEMCFG_SECT_GS12   0x04001000U
#define MEMCFG_SECT_GS13   0x04002000U
#define MEMCFG_SECT_GS14   0x04004000U
#define MEMCFG_SECT_GS15   0x04008000U
typedef enum { MEMCFG_GSRAMMASTER_CPU1 = 0, MEMCFG_GSRAMMASTER_CPU2 = 1 } MemCfg_GSRAMMasterSel;
void MemCfg_setGSRAMMasterSel(uint32_t ramSections, MemCfg_GSRAMMasterSel masterSel);

void Interrupt_initModule(void);
void Interrupt_initVectorTable(void);
void Interrupt_register(uint32_t interruptNumber, void (*handler)(void));
void Interrupt_enable(uint32_t interruptNumber);
void Interrupt_clearACKGroup(uint16_t group);

void CPUTimer_setPeriod(uint32_t base, uint32_t periodCount);
void CPUTimer_setPreScaler(uint32_t base, uint16_t prescaler);
void CPUTimer_startTimer(uint32_t base);
uint32_t CPUTimer_getTimerCount(uint32_t base);

typedef enum { IPC_CPU1_L_CPU2_R = 0, IPC_CPU2_L_CPU1_R = 1 } IPC_Type_t;
#define IPC_FLAG0 0x00000001U
#define IPC_FLAG1 0x00000002U
#define IPC_FLAG2 0x00000004U
void IPC_setFlagLtoR(IPC_Type_t ipcType, uint32_t flags);
void IPC_ackFlagRtoL(IPC_Type_t ipcType, uint32_t flags);
bool IPC_isFlagBusyLtoR(IPC_Type_t ipcType, uint32_t flags);
bool IPC_isFlagBusyRtoL(IPC_Type_t ipcType, uint32_t flags);

#endif /* PEC_FAKE_DRIVERLIB_H */
