/* device.h (host fake): C2000Ware's f2837xd device.h names the generated firmware uses. */
#ifndef PEC_FAKE_DEVICE_H
#define PEC_FAKE_DEVICE_H

#include "driverlib.h"

#define DEVICE_GPIO_PIN_LED1   31U
#define DEVICE_GPIO_PIN_LED2   34U

void Device_init(void);
void Device_initGPIO(void);
void fake_delay_us(uint32_t us);
void fake_eint(void);

#define DEVICE_DELAY_US(x) fake_delay_us((uint32_t)(x))
#define EINT fake_eint()
#define ERTM ((void)0)

#endif /* PEC_FAKE_DEVICE_H */
